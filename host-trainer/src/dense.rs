//! Dense-layer arithmetic on host buffers: the matrix product and the element-wise passes that
//! the hand-fused kernels ([`crate::fused_nets`], [`crate::ensemble_kernels`]) are built from.
//!
//! Every matrix is a row-major `&[f32]`; a layer's weight is `[in][out]` (burn's `x·W` layout)
//! and its bias `[out]`. A hidden activation is `max(z, s·z)` with slope `s` (0 for ReLU, 0.01
//! for the world model's LeakyReLU): its output has the sign of its input, so its derivative is
//! read back from the stored output and no pre-activation needs keeping.

use gemm::{gemm, Parallelism};
use serde::{Deserialize, Serialize};

/// Which implementation runs the networks' forward and backward passes. Both compute the same
/// definitions (SPEC §5, §6); they agree to rounding (tested), not bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kernels {
    /// Hand-fused host kernels: matrix products through `gemm` (the kernels burn-flex itself
    /// calls), each layer's bias and activation in one pass over the product, gradients written
    /// out by hand. CPU only.
    #[default]
    Fused,
    /// burn's tensor operations and autodiff on the [`crate::nets::Compute`] device (the
    /// reference, and the only path on CUDA).
    Burn,
}

impl Kernels {
    /// Parses the command-line spelling, `fused` or `burn`.
    pub fn from_name(name: &str) -> Result<Self, String> {
        match name {
            "fused" => Ok(Self::Fused),
            "burn" => Ok(Self::Burn),
            other => Err(format!("unknown kernels {other:?}: expected fused or burn")),
        }
    }

    /// The command-line spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fused => "fused",
            Self::Burn => "burn",
        }
    }
}

/// How a matrix operand is stored relative to the logical operand of the product.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stored {
    /// Row-major as used: an `r × c` operand stored `r × c`.
    AsIs,
    /// Row-major transposed: an `r × c` operand stored `c × r`.
    Transposed,
}

/// `c = a·b` (or `c += a·b` when `accumulate`), every matrix row-major, `a` logically `m × k`,
/// `b` logically `k × n`, `c` at least `m × n` (its first `m·n` values are the result).
/// Single-threaded: the callers parallelise over agents and ensemble members instead.
///
/// # Panics
/// If a slice is shorter than its shape needs (a programming error inside this module's callers,
/// which size every buffer from the same dimensions).
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    c: &mut [f32],
    a: &[f32],
    a_stored: Stored,
    b: &[f32],
    b_stored: Stored,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
) {
    assert!(
        c.len() >= m * n,
        "matmul: output holds {} < {m}×{n}",
        c.len()
    );
    assert!(a.len() >= m * k, "matmul: lhs holds {} < {m}×{k}", a.len());
    assert!(b.len() >= k * n, "matmul: rhs holds {} < {k}×{n}", b.len());
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    // (row stride, column stride) of each operand, in elements.
    let (a_rs, a_cs) = match a_stored {
        Stored::AsIs => (k as isize, 1),
        Stored::Transposed => (1, m as isize),
    };
    let (b_rs, b_cs) = match b_stored {
        Stored::AsIs => (n as isize, 1),
        Stored::Transposed => (1, k as isize),
    };
    // SAFETY: the asserts above guarantee that every element the strides address lies inside
    // its slice: `a` is read at `i·a_rs + p·a_cs < m·k` for i < m, p < k (both layouts), `b` at
    // `p·b_rs + j·b_cs < k·n`, and `c` is written at `i·n + j < m·n`. `c` is a unique borrow, so
    // it aliases neither input.
    unsafe {
        gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

/// `out ← act(out + bias)` row by row (`bias` broadcast over the rows) in one pass, where
/// `act(z) = z` for `z ≥ 0` and `slope·z` otherwise.
pub fn add_bias_activation(out: &mut [f32], bias: &[f32], slope: f32) {
    for row in out.chunks_exact_mut(bias.len()) {
        for (v, &b) in row.iter_mut().zip(bias) {
            let z = *v + b;
            // A select, not a branch: the loop vectorises.
            *v = if z < 0.0 { z * slope } else { z };
        }
    }
}

/// `out ← out + bias` row by row.
pub fn add_bias(out: &mut [f32], bias: &[f32]) {
    for row in out.chunks_exact_mut(bias.len()) {
        for (v, &b) in row.iter_mut().zip(bias) {
            *v += b;
        }
    }
}

/// Back through the activation of [`add_bias_activation`]: `grad ← grad · act'(z)`, with the
/// derivative read from the activation's output `out` (1 where it is positive, `slope`
/// elsewhere, as burn's `relu` backward gives 0 at 0).
pub fn scale_by_activation_slope(grad: &mut [f32], out: &[f32], slope: f32) {
    for (g, &a) in grad.iter_mut().zip(out) {
        *g *= if a > 0.0 { 1.0 } else { slope };
    }
}

/// `sums[j] = Σ_r m[r][j]`: the bias gradient of a layer from the gradient at its output.
pub fn sum_rows(m: &[f32], sums: &mut [f32]) {
    sums.fill(0.0);
    for row in m.chunks_exact(sums.len()) {
        for (s, &g) in sums.iter_mut().zip(row) {
            *s += g;
        }
    }
}

/// One linear layer `out = input·W + b` (then the activation of slope `slope`, if given) on
/// `rows` rows; `w` is `[in][out]`.
pub fn linear(
    out: &mut [f32],
    input: &[f32],
    rows: usize,
    (w, b): (&[f32], &[f32]),
    (fan_in, fan_out): (usize, usize),
    activation_slope: Option<f32>,
) {
    let out = &mut out[..rows * fan_out];
    matmul(
        out,
        input,
        Stored::AsIs,
        w,
        Stored::AsIs,
        (rows, fan_in, fan_out),
        false,
    );
    match activation_slope {
        Some(slope) => add_bias_activation(out, b, slope),
        None => add_bias(out, b),
    }
}

/// The parameter gradients of one linear layer, from its input and the gradient at its output
/// (before the bias): `gw = inputᵀ·grad_out`, `gb = Σ_rows grad_out`.
pub fn linear_param_grads(
    (gw, gb): (&mut [f32], &mut [f32]),
    input: &[f32],
    grad_out: &[f32],
    rows: usize,
    (fan_in, fan_out): (usize, usize),
) {
    matmul(
        gw,
        input,
        Stored::Transposed,
        grad_out,
        Stored::AsIs,
        (fan_in, rows, fan_out),
        false,
    );
    sum_rows(&grad_out[..rows * fan_out], gb);
}

/// The gradient at a linear layer's input, `grad_in = grad_out·Wᵀ` (`rows × in`).
pub fn linear_input_grad(
    grad_in: &mut [f32],
    grad_out: &[f32],
    w: &[f32],
    rows: usize,
    (fan_in, fan_out): (usize, usize),
) {
    matmul(
        &mut grad_in[..rows * fan_in],
        grad_out,
        Stored::AsIs,
        w,
        Stored::Transposed,
        (rows, fan_out, fan_in),
        false,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every layout combination of the product against a plain triple loop, with accumulation.
    #[test]
    fn matmul_matches_triple_loop_in_every_layout() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.91).cos()).collect();
        let at = |i: usize, p: usize, stored: Stored| match stored {
            Stored::AsIs => a[i * k + p],
            Stored::Transposed => a[p * m + i],
        };
        let bt = |p: usize, j: usize, stored: Stored| match stored {
            Stored::AsIs => b[p * n + j],
            Stored::Transposed => b[j * k + p],
        };
        for sa in [Stored::AsIs, Stored::Transposed] {
            for sb in [Stored::AsIs, Stored::Transposed] {
                for accumulate in [false, true] {
                    let mut c = vec![1.5f32; m * n];
                    matmul(&mut c, &a, sa, &b, sb, (m, k, n), accumulate);
                    for i in 0..m {
                        for j in 0..n {
                            let mut want: f64 = if accumulate { 1.5 } else { 0.0 };
                            for p in 0..k {
                                want += at(i, p, sa) as f64 * bt(p, j, sb) as f64;
                            }
                            let got = c[i * n + j] as f64;
                            assert!((got - want).abs() < 1e-5, "{sa:?} {sb:?} {accumulate}");
                        }
                    }
                }
            }
        }
        // An empty inner dimension gives zeros (or leaves the accumulator as it was).
        let mut c = vec![2.0f32; 4];
        matmul(
            &mut c,
            &[],
            Stored::AsIs,
            &[],
            Stored::AsIs,
            (2, 0, 2),
            false,
        );
        assert_eq!(c, vec![0.0; 4]);
    }

    #[test]
    fn activation_and_its_slope() {
        let mut out = vec![-2.0f32, 0.0, 3.0, -0.5];
        add_bias_activation(&mut out, &[1.0, -1.0], 0.1);
        // z = [-1, -1, 4, -1.5] → [-0.1, -0.1, 4, -0.15]
        let want = [-0.1f32, -0.1, 4.0, -0.15];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-7);
        }
        let mut g = vec![1.0f32; 4];
        scale_by_activation_slope(&mut g, &out, 0.1);
        assert_eq!(g, vec![0.1, 0.1, 1.0, 0.1]);
        let mut sums = vec![9.0f32; 2];
        sum_rows(&[1.0, 2.0, 3.0, 4.0], &mut sums);
        assert_eq!(sums, vec![4.0, 6.0]);
    }
}
