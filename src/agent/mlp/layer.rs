//! A fully connected layer inside a network's flat parameter vector: its
//! tensors' names and offsets, its initialisation, and its batched forward
//! and backward passes (one `gemm` each).

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut, Dyn, MatrixView};
use rand::Rng;
use rand_distr::StandardNormal;

/// One named tensor inside a network's flat parameter vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// Name as stored in the checkpoint, e.g. `fc1.weight` (the network prefix,
    /// such as `actor.`, is added by the checkpoint).
    pub name: String,
    /// Row-major shape: `[out, in]` for a weight, `[out]` for a bias.
    pub shape: Vec<usize>,
    /// Offset of the first element in the flat parameter vector.
    pub offset: usize,
}

impl TensorSpec {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True when the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Half-width of the uniform initialisation of output layers (Lillicrap et al. 2016).
pub(super) const OUTPUT_INIT: f64 = 3e-3;

/// How a fully connected layer's weights are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Init {
    /// He (Kaiming) normal, std `sqrt(2 / fan_in)`: the usual choice before a ReLU.
    He,
    /// Uniform in `[-lim, lim]`: DDPG's (Lillicrap et al.) small output layer,
    /// so the first policy and values are nearly constant and not saturated.
    Uniform(f64),
}

/// A fully connected layer: where its weight and bias live in the flat vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Linear {
    /// Input width.
    pub n_in: usize,
    /// Output width.
    pub n_out: usize,
    /// Offset of `Wt` (`n_in x n_out`, column major).
    pub w_off: usize,
    /// Offset of the bias (`n_out`).
    pub b_off: usize,
}

impl Linear {
    /// Appends a layer called `name` to a parameter layout.
    pub(super) fn push(
        tensors: &mut Vec<TensorSpec>,
        len: &mut usize,
        name: &str,
        n_in: usize,
        n_out: usize,
    ) -> Self {
        let w_off = *len;
        tensors.push(TensorSpec {
            name: format!("{name}.weight"),
            shape: vec![n_out, n_in],
            offset: w_off,
        });
        *len += n_in * n_out;
        let b_off = *len;
        tensors.push(TensorSpec {
            name: format!("{name}.bias"),
            shape: vec![n_out],
            offset: b_off,
        });
        *len += n_out;
        Self {
            n_in,
            n_out,
            w_off,
            b_off,
        }
    }

    pub(super) fn init<R: Rng>(&self, p: &mut [f64], init: Init, bias: f64, rng: &mut R) {
        let w = &mut p[self.w_off..self.w_off + self.n_in * self.n_out];
        match init {
            Init::He => {
                let std = (2.0 / self.n_in as f64).sqrt();
                for v in w {
                    let z: f64 = rng.sample(StandardNormal);
                    *v = std * z;
                }
            }
            Init::Uniform(lim) => {
                for v in w {
                    *v = rng.random_range(-lim..lim);
                }
            }
        }
        p[self.b_off..self.b_off + self.n_out].fill(bias);
    }

    /// `z = x Wt + 1 b^T` for the whole batch (`z` is `batch x n_out`).
    pub fn forward(&self, p: &[f64], x: &DMatrix<f64>, z: &mut DMatrix<f64>) {
        self.affine(p, x, z, false);
    }

    /// `z += x Wt + 1 b^T`: the second branch of a sum node.
    pub(super) fn forward_add(&self, p: &[f64], x: &DMatrix<f64>, z: &mut DMatrix<f64>) {
        self.affine(p, x, z, true);
    }

    /// Layers at least this wide on both sides use nalgebra's packed `gemm`
    /// (matrixmultiply); narrower ones the column kernels below, which beat
    /// it there (measured: the seed's 10-wide networks update in 50 us
    /// instead of 59, the 32-wide ones are faster packed).
    pub const PACKED_MIN: usize = 16;

    pub(super) fn packed(&self) -> bool {
        self.n_in >= Self::PACKED_MIN && self.n_out >= Self::PACKED_MIN
    }

    pub(super) fn wt<'a>(&self, p: &'a [f64]) -> DMatrixView<'a, f64> {
        DMatrixView::from_slice(
            &p[self.w_off..self.w_off + self.n_in * self.n_out],
            self.n_in,
            self.n_out,
        )
    }

    /// `W = Wt^T` as a strided view (no copy).
    pub(super) fn w<'a>(&self, p: &'a [f64]) -> MatrixView<'a, f64, Dyn, Dyn, Dyn, Dyn> {
        DMatrixView::from_slice_with_strides(
            &p[self.w_off..self.w_off + self.n_in * self.n_out],
            self.n_out,
            self.n_in,
            self.n_in,
            1,
        )
    }

    /// The batched affine map. Narrow layers go column by column: each
    /// output column is its bias plus `n_in` scaled input columns
    /// (contiguous `axpy`s over the batch, which the compiler vectorises).
    pub(super) fn affine(&self, p: &[f64], x: &DMatrix<f64>, z: &mut DMatrix<f64>, add: bool) {
        if self.packed() {
            z.gemm(1.0, x, &self.wt(p), if add { 1.0 } else { 0.0 });
            for (j, &b) in p[self.b_off..self.b_off + self.n_out].iter().enumerate() {
                z.column_mut(j).add_scalar_mut(b);
            }
            return;
        }
        let b = x.nrows();
        debug_assert_eq!(x.ncols(), self.n_in);
        debug_assert_eq!(z.shape(), (b, self.n_out));
        let xs = x.as_slice();
        let wt = &p[self.w_off..self.w_off + self.n_in * self.n_out];
        let bias = &p[self.b_off..self.b_off + self.n_out];
        for (j, zc) in z.as_mut_slice().chunks_exact_mut(b).enumerate() {
            if add {
                zc.iter_mut().for_each(|v| *v += bias[j]);
            } else {
                zc.fill(bias[j]);
            }
            for (xc, &w) in xs
                .chunks_exact(b)
                .zip(&wt[j * self.n_in..(j + 1) * self.n_in])
            {
                axpy(w, xc, zc);
            }
        }
    }

    /// Parameter gradients `dWt = x^T dz`, `db = 1^T dz` (overwritten).
    pub fn backward_params(&self, g: &mut [f64], x: &DMatrix<f64>, dz: &DMatrix<f64>) {
        if self.packed() {
            let mut dwt = DMatrixViewMut::from_slice(
                &mut g[self.w_off..self.w_off + self.n_in * self.n_out],
                self.n_in,
                self.n_out,
            );
            dwt.gemm_tr(1.0, x, dz, 0.0);
            for (j, db) in g[self.b_off..self.b_off + self.n_out]
                .iter_mut()
                .enumerate()
            {
                *db = dz.column(j).sum();
            }
            return;
        }
        let b = x.nrows();
        let xs = x.as_slice();
        let (gw, gb) = g[self.w_off..self.b_off + self.n_out].split_at_mut(self.b_off - self.w_off);
        for (j, dzc) in dz.as_slice().chunks_exact(b).enumerate() {
            for (k, xc) in xs.chunks_exact(b).enumerate() {
                gw[j * self.n_in + k] = dot(xc, dzc);
            }
            gb[j] = dzc.iter().sum();
        }
    }

    /// Input gradient `dx = dz W` (overwritten).
    pub fn backward_input(&self, p: &[f64], dz: &DMatrix<f64>, dx: &mut DMatrix<f64>) {
        if self.packed() {
            dx.gemm(1.0, dz, &self.w(p), 0.0);
            return;
        }
        let b = dz.nrows();
        debug_assert_eq!(dx.shape(), (b, self.n_in));
        let wt = &p[self.w_off..self.w_off + self.n_in * self.n_out];
        let dzs = dz.as_slice();
        for (k, dxc) in dx.as_mut_slice().chunks_exact_mut(b).enumerate() {
            dxc.fill(0.0);
            for (j, dzc) in dzs.chunks_exact(b).enumerate() {
                axpy(wt[j * self.n_in + k], dzc, dxc);
            }
        }
    }
}

/// `y += a x` over equal-length slices.
#[inline(always)]
fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `x . y` with four partial sums (so the loop vectorises without
/// reassociating a single sum).
#[inline(always)]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (xc, xr) = x.split_at(x.len() - x.len() % 4);
    let (yc, yr) = y.split_at(xc.len());
    for (a, b) in xc.chunks_exact(4).zip(yc.chunks_exact(4)) {
        for i in 0..4 {
            acc[i] += a[i] * b[i];
        }
    }
    let tail: f64 = xr.iter().zip(yr).map(|(a, b)| a * b).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Resizes a cache matrix to `rows x cols` (allocates only when the shape changes).
pub(super) fn ensure(m: &mut DMatrix<f64>, rows: usize, cols: usize) {
    if m.shape() != (rows, cols) {
        *m = DMatrix::zeros(rows, cols);
    }
}

/// In-place ReLU.
pub(super) fn relu(z: &mut DMatrix<f64>) {
    // A plain slice loop: `max` lowers to a vector instruction.
    for v in z.as_mut_slice() {
        *v = v.max(0.0);
    }
}

/// `dz = dh` where the ReLU output `h` was positive, else 0 (in place on `dh`).
pub(super) fn relu_backward(h: &DMatrix<f64>, dh: &mut DMatrix<f64>) {
    // Branch-free select over slices, so the loop vectorises.
    for (d, &h) in dh.as_mut_slice().iter_mut().zip(h.as_slice()) {
        *d = if h > 0.0 { *d } else { 0.0 };
    }
}
