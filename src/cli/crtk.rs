//! `neuroretract crtk`: the co-simulation as a CRTK device over ROS 2
//! (`crtk device`), and any controller with the shield in front of it as
//! a CRTK client (`crtk client`). A thin adapter over [`crate::crtk`].

use std::net::IpAddr;
use std::path::PathBuf;

use super::TaskArgs;
use crate::crtk::{ClientOptions, Clock, DeviceOptions, Network};
use crate::env::EnvKind;
use crate::run::eval::{ControllerKind, Request};

/// Options of `crtk`.
#[derive(Debug, clap::Args)]
pub struct CrtkArgs {
    /// Device or client.
    #[command(subcommand)]
    pub command: CrtkCommand,
}

/// The two sides.
#[derive(Debug, clap::Subcommand)]
pub enum CrtkCommand {
    /// The co-simulation as a CRTK device: publishes measured_cf,
    /// measured_cp, measured_cv, measured_js (arm), operating_state and
    /// observation under /NS, obeys servo_cv (and servo_cp, a position on
    /// the retraction line) through its shield; prints
    /// its report (JSON, one line) at the end.
    Device(DeviceArgs),
    /// A controller as a CRTK client of the device on /NS, with the shield
    /// in front of it; publishes servo_cv, shield/raw_servo_cv and
    /// shield/intervention; prints its report (JSON, one line) at the end.
    Client(ClientArgs),
}

/// Where the DDS participant talks.
#[derive(Debug, clap::Args)]
pub struct NetworkArgs {
    /// The ROS 2 namespace of the device's topics, such as `retractor`.
    #[arg(long)]
    pub ns: String,
    /// The ROS 2 domain (`ROS_DOMAIN_ID`), 0 to 232.
    #[arg(long, default_value_t = 0)]
    pub domain: u16,
    /// An address of the network interface to talk on (repeatable; default
    /// every interface). On a robot, the address on the robot's network;
    /// `127.0.0.1` keeps the traffic on this machine.
    #[arg(long = "interface", value_name = "ADDRESS")]
    pub interfaces: Vec<IpAddr>,
}

impl NetworkArgs {
    fn network(&self) -> Network {
        Network {
            domain_id: self.domain,
            interfaces: self.interfaces.clone(),
        }
    }
}

/// Options of `crtk device`.
#[derive(Debug, clap::Args)]
pub struct DeviceArgs {
    /// The task.
    #[command(flatten)]
    pub task: TaskArgs,
    /// The namespace and network.
    #[command(flatten)]
    pub net: NetworkArgs,
    /// Environment.
    #[arg(long, value_enum, default_value = "kinematic")]
    pub env: EnvKind,
    /// Arm URDF for `--env arm` (default: the project's `urdf/retractor_arm.urdf`).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Seed of the first episode; episode `k` uses `seed + k`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes to run.
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    /// The clock: `lock-step` (one step per command, deterministic) or
    /// `free` (one step per control period, holding the last command).
    #[arg(long, value_enum, default_value = "lock-step")]
    pub clock: Clock,
    /// The longest wait for a command (lock-step) or for the first command
    /// (free), s; past it the blade is stopped and the device ends.
    #[arg(long = "timeout-s", default_value_t = 10.0)]
    pub timeout_s: f64,
    /// Free clock: a command older than this is not obeyed, the blade is
    /// stopped, s (default: one control period).
    #[arg(long = "watchdog-s")]
    pub watchdog_s: Option<f64>,
}

/// Options of `crtk client`.
#[derive(Debug, clap::Args)]
pub struct ClientArgs {
    /// The task (the device's).
    #[command(flatten)]
    pub task: TaskArgs,
    /// The namespace and network.
    #[command(flatten)]
    pub net: NetworkArgs,
    /// Controller (the names `eval --controller` takes).
    /// Default `eq1`, or `agent` when `--agent` is given.
    #[arg(long, value_enum)]
    pub controller: Option<ControllerKind>,
    /// Run folder (or `.safetensors` file) of the agent for `--controller agent`.
    #[arg(long)]
    pub agent: Option<PathBuf>,
    /// Speed of the constant controller, m/s (default: the task's v_max).
    #[arg(long = "speed")]
    pub speed_m_s: Option<f64>,
    /// The device's environment (sizes the controller and the shield).
    #[arg(long, value_enum, default_value = "kinematic")]
    pub env: EnvKind,
    /// Arm URDF for `--env arm`.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// The device's first seed (the shield's envelope covers its patients).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// No shield in front of the controller (the device's own still acts).
    #[arg(long)]
    pub no_shield: bool,
    /// The longest silence of the device, s: past it the client stops
    /// commanding and fails.
    #[arg(long = "timeout-s", default_value_t = 10.0)]
    pub timeout_s: f64,
}

/// Run `crtk`.
pub fn run(args: CrtkArgs) -> anyhow::Result<()> {
    match args.command {
        CrtkCommand::Device(a) => {
            let config = a.task.resolve()?;
            let options = DeviceOptions {
                ns: a.net.ns.clone(),
                network: a.net.network(),
                env: a.env,
                urdf: a.urdf.clone(),
                seed: a.seed,
                episodes: a.episodes,
                clock: a.clock,
                timeout_s: a.timeout_s,
                watchdog_s: a.watchdog_s,
            };
            let report = crate::crtk::run_device(&config, &options)?;
            println!("{}", serde_json::to_string(&report)?);
            match &report.stopped {
                Some(why) => Err(crate::Error::Failed {
                    what: format!("crtk device {}", report.namespace),
                    message: format!("stopped the blade: {why}"),
                }
                .into()),
                None => Ok(()),
            }
        }
        CrtkCommand::Client(a) => {
            let controller = ControllerKind::resolve(a.controller, a.agent.as_deref())?;
            let config = a.task.resolve()?;
            let request = Request {
                controller,
                env: a.env,
                speed_m_s: a.speed_m_s,
                agent: a.agent.clone(),
                urdf: a.urdf.clone(),
                seed: a.seed,
                episodes: 1,
                randomize: false,
                dp_gap: false,
                tilt_gain: None,
                clinical_optimum: false,
                film: false,
            };
            let options = ClientOptions {
                ns: a.net.ns.clone(),
                network: a.net.network(),
                request,
                shield: !a.no_shield,
                timeout_s: a.timeout_s,
            };
            let report = crate::crtk::run_client(&config, &options)?;
            println!("{}", serde_json::to_string(&report)?);
            Ok(())
        }
    }
}
