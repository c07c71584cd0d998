//! Reading a CRTK stream back from an MCAP file: the measured force
//! (`measured_cf`), the measured pose (`measured_cp`) and the commanded
//! velocity (`servo_cv`) of one namespace, and the operating room's
//! signals (`room/*`) when it has them, decoded from CDR, with the file's
//! metadata records. The reader takes any file with those ROS 2
//! messages (written here, by `ros2 bag record` with the MCAP storage, or
//! by a robot's own logger); every malformed byte is an error naming the
//! file, the topic and the message, never a panic.

use std::collections::BTreeMap;
use std::path::Path;

use super::mcap::topic;
use crate::error::{Error, Result};

/// A vector message of the stream: its header stamp (ns since the file's
/// clock's zero), its frame and the vector (force, N; position, m; or
/// linear velocity, m/s).
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Header stamp, ns.
    pub stamp_ns: u64,
    /// Header `frame_id`.
    pub frame_id: String,
    /// The message's vector: `force` of a wrench, `position` of a pose,
    /// `linear` of a twist.
    pub value: [f64; 3],
}

/// A scalar message of the stream (`std_msgs/msg/Float64`, or
/// `std_msgs/msg/Bool` as 0 or 1): its log time, ns, and its value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scalar {
    /// The record's log time, ns.
    pub log_ns: u64,
    /// The value.
    pub value: f64,
}

/// The operating room's signals of a surgery episode (`room/*`, see
/// `record::mcap_topic`), each in log-time order; empty when the file has
/// none.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RoomStream {
    /// `room/demand`: 1 while the surgeon needs the exposure, else 0.
    pub demand: Vec<Scalar>,
    /// `room/mean_arterial_mmhg`: the arterial line's mean pressure, mmHg.
    pub mean_arterial_mmhg: Vec<Scalar>,
    /// `room/exposure_m`: the exposure needed (or last needed), m.
    pub exposure_m: Vec<Scalar>,
    /// `room/flow_fraction`: the flow monitor's reading, flow over normal.
    pub flow_fraction: Vec<Scalar>,
}

/// One namespace's CRTK stream, each topic in stamp order (ties keep the
/// file's order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CrtkStream {
    /// `measured_cf` (`geometry_msgs/msg/WrenchStamped`): the force, N.
    pub measured_cf: Vec<Sample>,
    /// `measured_cp` (`geometry_msgs/msg/PoseStamped`): the position, m.
    pub measured_cp: Vec<Sample>,
    /// `servo_cv` (`geometry_msgs/msg/TwistStamped`): the linear
    /// velocity commanded, m/s.
    pub servo_cv: Vec<Sample>,
    /// The operating room's signals, if recorded.
    pub room: RoomStream,
    /// The file's metadata records by name (`neuroretract`, `episode_0`,
    /// ...), each a map of strings.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Little-endian CDR (the encapsulation ROS 2 writes), bounds-checked.
struct Cdr<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> std::result::Result<Self, String> {
        match data.get(..4) {
            Some([0, 1, _, _]) => Ok(Self { data, at: 4 }),
            Some([0, 0, _, _]) => Err("big-endian CDR is not supported".into()),
            Some(h) => Err(format!("unknown CDR encapsulation {h:?}")),
            None => Err(format!("{} bytes, shorter than a CDR header", data.len())),
        }
    }

    fn take(&mut self, n: usize, align: usize) -> std::result::Result<&'a [u8], String> {
        // Alignment counts from the end of the 4-byte encapsulation header.
        let pad = (align - (self.at - 4) % align) % align;
        let start = self.at + pad;
        let end = start
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| {
                format!(
                    "ends at byte {} where {n} more were expected at byte {start}",
                    self.data.len()
                )
            })?;
        self.at = end;
        Ok(&self.data[start..end])
    }

    fn u32(&mut self) -> std::result::Result<u32, String> {
        let b = self.take(4, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn f64(&mut self) -> std::result::Result<f64, String> {
        let b = self.take(8, 8)?;
        let mut a = [0; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    fn xyz(&mut self) -> std::result::Result<[f64; 3], String> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }

    fn string(&mut self) -> std::result::Result<String, String> {
        let n = self.u32()? as usize;
        if n == 0 {
            return Err("a string of length 0 (CDR strings carry their NUL)".into());
        }
        let b = self.take(n, 1)?;
        if b[n - 1] != 0 {
            return Err("a string without its terminating NUL".into());
        }
        String::from_utf8(b[..n - 1].to_vec()).map_err(|_| "a string that is not UTF-8".into())
    }

    /// `std_msgs/Header`: the stamp as ns (a negative or out-of-range
    /// nanosecond field is an error) and the frame.
    fn header(&mut self) -> std::result::Result<(u64, String), String> {
        let sec = self.u32()? as i32;
        let nanosec = self.u32()?;
        if sec < 0 || nanosec >= 1_000_000_000 {
            return Err(format!("header stamp {sec} s {nanosec} ns is not a time"));
        }
        let frame = self.string()?;
        Ok((sec as u64 * 1_000_000_000 + u64::from(nanosec), frame))
    }
}

/// Decode a header and the first vector after it (the layout of
/// WrenchStamped, PoseStamped and TwistStamped alike).
fn decode_sample(data: &[u8]) -> std::result::Result<Sample, String> {
    let mut c = Cdr::new(data)?;
    let (stamp_ns, frame_id) = c.header()?;
    let value = c.xyz()?;
    Ok(Sample {
        stamp_ns,
        frame_id,
        value,
    })
}

/// Decode a `std_msgs/msg/Float64` (`bool: false`) or a
/// `std_msgs/msg/Bool` (`bool: true`, as 0 or 1).
fn decode_scalar(data: &[u8], bool: bool) -> std::result::Result<f64, String> {
    let mut c = Cdr::new(data)?;
    if bool {
        match c.take(1, 1)? {
            [0] => Ok(0.0),
            [1] => Ok(1.0),
            b => Err(format!("a bool of byte {}, not 0 or 1", b[0])),
        }
    } else {
        c.f64()
    }
}

/// The ROS 2 type each topic must carry.
fn expected_schema(name: &str) -> Option<&'static str> {
    match name {
        topic::MEASURED_CF => Some("geometry_msgs/msg/WrenchStamped"),
        topic::MEASURED_CP => Some("geometry_msgs/msg/PoseStamped"),
        topic::SERVO_CV => Some("geometry_msgs/msg/TwistStamped"),
        topic::ROOM_DEMAND => Some("std_msgs/msg/Bool"),
        topic::ROOM_MEAN_ARTERIAL_MMHG | topic::ROOM_EXPOSURE_M | topic::ROOM_FLOW_FRACTION => {
            Some("std_msgs/msg/Float64")
        }
        _ => None,
    }
}

/// The key a topic's messages are counted under (each topic its own).
fn name_key(name: &str) -> &'static str {
    [
        topic::MEASURED_CF,
        topic::MEASURED_CP,
        topic::SERVO_CV,
        topic::ROOM_DEMAND,
        topic::ROOM_MEAN_ARTERIAL_MMHG,
        topic::ROOM_EXPOSURE_M,
        topic::ROOM_FLOW_FRACTION,
    ]
    .into_iter()
    .find(|t| *t == name)
    .unwrap_or("other")
}

/// The longest record (or chunk) the reader takes, bytes: it allocates
/// what a record's length claims, so a damaged length is refused before it
/// is believed (writers cut chunks at a few MiB).
pub const MAX_RECORD_BYTES: usize = 256 << 20;

/// A channel of the file: its topic, message encoding and schema name.
struct ChannelInfo {
    topic: String,
    encoding: String,
    schema: Option<String>,
}

/// Every record of `bytes` in file order, through the `mcap` crate's
/// sans-io reader with the record length limit (chunks decompressed, CRCs
/// checked), handed to `each`.
fn for_each_record(
    bytes: &[u8],
    mut each: impl FnMut(::mcap::records::Record<'_>) -> std::result::Result<(), String>,
) -> std::result::Result<(), String> {
    use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default().with_record_length_limit(MAX_RECORD_BYTES),
    );
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| format!("not a readable MCAP file: {e}"))? {
            LinearReadEvent::ReadRequest(n) => {
                let n = n.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                let record = ::mcap::parse_record(opcode, data)
                    .map_err(|e| format!("not a readable MCAP file: {e}"))?;
                each(record)?;
            }
        }
    }
    Ok(())
}

/// Read the CRTK stream of `namespace` (`/neuroretract`, or a robot's) from
/// the MCAP file at `path`. Errors (exit 2) name the file and, for a bad
/// message, its topic and index: a file that is not MCAP or is cut short,
/// a topic of the wrong type or encoding, a malformed CDR message, a
/// namespace with no `servo_cv`, `measured_cf` or `measured_cp`.
pub fn read_crtk_stream(path: &Path, namespace: &str) -> Result<CrtkStream> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::io(&shown, e.to_string()))?;
    let ns = namespace.trim_end_matches('/');
    if !ns.starts_with('/') || ns.len() < 2 {
        return Err(Error::invalid(
            "--ns",
            namespace,
            "must name a namespace such as /neuroretract",
        ));
    }
    let bad = |message: String| Error::config(&shown, message);
    let mut stream = CrtkStream::default();
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut counts: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut read = |record: ::mcap::records::Record<'_>| -> std::result::Result<(), String> {
        use ::mcap::records::Record;
        let (header, data) = match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
                return Ok(());
            }
            Record::Channel(c) => {
                channels.insert(
                    c.id,
                    ChannelInfo {
                        topic: c.topic,
                        encoding: c.message_encoding,
                        schema: schemas.get(&c.schema_id).cloned(),
                    },
                );
                return Ok(());
            }
            Record::Metadata(m) => {
                stream.metadata.insert(m.name, m.metadata);
                return Ok(());
            }
            Record::Message { header, data } => (header, data),
            _ => return Ok(()),
        };
        let channel = channels.get(&header.channel_id).ok_or_else(|| {
            format!(
                "a message on channel {} before its channel record",
                header.channel_id
            )
        })?;
        let Some(name) = channel
            .topic
            .strip_prefix(ns)
            .and_then(|t| t.strip_prefix('/'))
        else {
            return Ok(());
        };
        let Some(schema) = expected_schema(name) else {
            return Ok(());
        };
        let k = counts.entry(name_key(name)).or_default();
        let index = *k;
        *k += 1;
        let what = format!("topic {} message {index}", channel.topic);
        if channel.schema.as_deref() != Some(schema) || channel.encoding != "cdr" {
            return Err(format!(
                "{what}: carries {} in {:?}; expected {schema} in cdr",
                channel.schema.as_deref().unwrap_or("no schema"),
                channel.encoding
            ));
        }
        let room = match name {
            topic::ROOM_DEMAND => Some(&mut stream.room.demand),
            topic::ROOM_MEAN_ARTERIAL_MMHG => Some(&mut stream.room.mean_arterial_mmhg),
            topic::ROOM_EXPOSURE_M => Some(&mut stream.room.exposure_m),
            topic::ROOM_FLOW_FRACTION => Some(&mut stream.room.flow_fraction),
            _ => None,
        };
        if let Some(list) = room {
            let value = decode_scalar(&data, name == topic::ROOM_DEMAND)
                .map_err(|e| format!("{what}: {e}"))?;
            if !value.is_finite() {
                return Err(format!("{what}: {value}, not a finite number"));
            }
            list.push(Scalar {
                log_ns: header.log_time,
                value,
            });
            return Ok(());
        }
        let sample = decode_sample(&data).map_err(|e| format!("{what}: {e}"))?;
        if let Some(i) = sample.value.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "{what}: component {i} is {}, not a finite number",
                sample.value[i]
            ));
        }
        match name {
            topic::MEASURED_CF => stream.measured_cf.push(sample),
            topic::MEASURED_CP => stream.measured_cp.push(sample),
            _ => stream.servo_cv.push(sample),
        }
        Ok(())
    };
    for_each_record(&bytes, &mut read).map_err(bad)?;
    for (name, list) in [
        (topic::SERVO_CV, &stream.servo_cv),
        (topic::MEASURED_CF, &stream.measured_cf),
        (topic::MEASURED_CP, &stream.measured_cp),
    ] {
        if list.is_empty() {
            return Err(bad(format!("no {ns}/{name} messages (is --ns right?)")));
        }
    }
    for list in [
        &mut stream.servo_cv,
        &mut stream.measured_cf,
        &mut stream.measured_cp,
    ] {
        list.sort_by_key(|s| s.stamp_ns);
    }
    let r = &mut stream.room;
    for list in [
        &mut r.demand,
        &mut r.mean_arterial_mmhg,
        &mut r.exposure_m,
        &mut r.flow_fraction,
    ] {
        list.sort_by_key(|s| s.log_ns);
    }
    Ok(stream)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::mcap::{CdrWriter, Stamp};

    #[test]
    fn a_written_header_and_vector_decode_to_the_same_values() {
        let mut c = CdrWriter::new();
        c.header(Stamp::of_s(12.25).unwrap(), "world");
        c.xyz([1.5, -2.0, 3.0e-9]);
        c.xyz([0.0; 3]);
        let s = decode_sample(&c.finish()).unwrap();
        assert_eq!(s.stamp_ns, 12_250_000_000);
        assert_eq!(s.frame_id, "world");
        assert_eq!(s.value, [1.5, -2.0, 3.0e-9]);
    }

    #[test]
    fn every_cut_of_a_message_is_an_error_not_a_panic() {
        let mut c = CdrWriter::new();
        c.header(Stamp::of_s(1.0).unwrap(), "world");
        c.xyz([1.0, 2.0, 3.0]);
        let full = c.finish();
        for n in 0..full.len() {
            let e = decode_sample(&full[..n]).unwrap_err();
            assert!(!e.is_empty());
        }
        let mut big = full.clone();
        big[1] = 0;
        assert!(decode_sample(&big).unwrap_err().contains("big-endian"));
        // A string length past the end.
        let mut long = full.clone();
        long[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_sample(&long).is_err());
    }
}
