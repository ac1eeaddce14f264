//! Dense-layer arithmetic on host buffers: the matrix product and the element-wise passes that
//! the hand-fused kernels ([`crate::nn::fused`], [`crate::nn::ensemble`]) are built from.
//!
//! Every matrix is a row-major `&[f32]`; a layer's weight is `[in][out]` (burn's `x·W` layout)
//! and its bias `[out]`. A hidden activation is `max(z, s·z)` with slope `s` (0 for ReLU, 0.01
//! for the world model's LeakyReLU): its output has the sign of its input, so its derivative is
//! read back from the stored output and no pre-activation needs keeping.

use gemm::{gemm, Parallelism};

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
    if k <= TINY_INNER {
        tiny_inner_product(c, a, a_stored, b, b_stored, (m, k, n), accumulate);
        return;
    }
    if n <= NARROW_OUTPUT && m > n {
        narrow_product(c, a, a_stored, b, b_stored, (m, k, n), accumulate);
        return;
    }
    gemm_product(c, a, a_stored, b, b_stored, (m, k, n), accumulate, false);
}

/// Inner dimensions up to this size run as plain loops: `gemm` packs and dispatches for them as
/// for a long product, which costs several times the arithmetic (a 256 × 1 × 256 outer product
/// took 16 µs through it).
const TINY_INNER: usize = 4;

/// Outputs up to this many columns are computed column-major and then transposed: for a
/// row-major output `gemm` makes the output's columns its vector dimension, so 2 columns fill
/// 2 of a register's 16 lanes (a 128 × 128 × 2 head ran at 7 GFLOP/s).
const NARROW_OUTPUT: usize = 4;

/// `c (+)= a·b` for `k ≤ TINY_INNER`: one pass over each output row, `c_i (+)= Σ_p a_ip·b_p`,
/// with `b`'s rows made contiguous first.
fn tiny_inner_product(
    c: &mut [f32],
    a: &[f32],
    a_stored: Stored,
    b: &[f32],
    b_stored: Stored,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
) {
    let b_rows = match b_stored {
        Stored::AsIs => None,
        Stored::Transposed => {
            let mut t = crate::kernels::scratch::Buf::uninit(k * n);
            for p in 0..k {
                for j in 0..n {
                    t[p * n + j] = b[j * k + p];
                }
            }
            Some(t)
        }
    };
    let b_rows: &[f32] = b_rows.as_deref().unwrap_or(&b[..k * n]);
    let a_transposed = a_stored == Stored::Transposed;
    tiny_inner_rows(&mut c[..m * n], a, a_transposed, b_rows, m, k, accumulate);
}

crate::wide_fn! {
    /// The rows of [`tiny_inner_product`]: `c` is `m × n`, `b_rows` is `k × n`.
    fn tiny_inner_rows(
        c: &mut [f32],
        a: &[f32],
        a_transposed: bool,
        b_rows: &[f32],
        m: usize,
        k: usize,
        accumulate: bool,
    ) {
        let n = c.len() / m;
        for (i, row) in c.chunks_exact_mut(n).enumerate() {
            for p in 0..k {
                let x = if a_transposed { a[p * m + i] } else { a[i * k + p] };
                let b_row = &b_rows[p * n..(p + 1) * n];
                if p == 0 && !accumulate {
                    for (v, &w) in row.iter_mut().zip(b_row) {
                        *v = x * w;
                    }
                } else {
                    for (v, &w) in row.iter_mut().zip(b_row) {
                        *v += x * w;
                    }
                }
            }
        }
    }
}

/// `c (+)= a·b` for `n ≤ NARROW_OUTPUT`: `gemm` writes a column-major temporary, so that the
/// `m` rows are its vector dimension, and the temporary is transposed into `c`. (Dot products
/// of `a`'s rows with `b`'s columns in 512-bit registers were faster alone, about 4 against
/// 7 µs on 128 × 128 × 2, but the gradient steps were 5–11 ms per env step slower with them at
/// one thread, in three alternated pairs.)
fn narrow_product(
    c: &mut [f32],
    a: &[f32],
    a_stored: Stored,
    b: &[f32],
    b_stored: Stored,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
) {
    if n == 1 {
        // One column: row-major and column-major are the same layout.
        gemm_product(c, a, a_stored, b, b_stored, (m, k, n), accumulate, true);
        return;
    }
    let mut t = crate::kernels::scratch::Buf::uninit(m * n);
    gemm_product(&mut t, a, a_stored, b, b_stored, (m, k, n), false, true);
    for (i, row) in c[..m * n].chunks_exact_mut(n).enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let x = t[j * m + i];
            *v = if accumulate { *v + x } else { x };
        }
    }
}

/// The `gemm` call: `c` row-major (`m × n`), or column-major (`c[i + j·m]`) when
/// `column_major_out`.
#[allow(clippy::too_many_arguments)]
fn gemm_product(
    c: &mut [f32],
    a: &[f32],
    a_stored: Stored,
    b: &[f32],
    b_stored: Stored,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
    column_major_out: bool,
) {
    // (row stride, column stride) of each operand, in elements.
    let (a_rs, a_cs) = match a_stored {
        Stored::AsIs => (k as isize, 1),
        Stored::Transposed => (1, m as isize),
    };
    let (b_rs, b_cs) = match b_stored {
        Stored::AsIs => (n as isize, 1),
        Stored::Transposed => (1, k as isize),
    };
    let (c_rs, c_cs) = if column_major_out {
        (1, m as isize)
    } else {
        (n as isize, 1)
    };
    // SAFETY: `matmul`'s asserts guarantee that every element the strides address lies inside
    // its slice: `a` is read at `i·a_rs + p·a_cs < m·k` for i < m, p < k (both layouts), `b` at
    // `p·b_rs + j·b_cs < k·n`, and `c` is written at `i·c_rs + j·c_cs < m·n` (both layouts; the
    // temporaries of `narrow_product` hold `m·n` values). `c` is a unique borrow, so it aliases
    // neither input.
    unsafe {
        gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            c_cs,
            c_rs,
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

crate::wide_fn! {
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
}

crate::wide_fn! {
    /// `out ← out + bias` row by row.
    pub fn add_bias(out: &mut [f32], bias: &[f32]) {
        for row in out.chunks_exact_mut(bias.len()) {
            for (v, &b) in row.iter_mut().zip(bias) {
                *v += b;
            }
        }
    }
}

crate::wide_fn! {
    /// Back through the activation of [`add_bias_activation`]: `grad ← grad · act'(z)`, with the
    /// derivative read from the activation's output `out` (1 where it is positive, `slope`
    /// elsewhere, as burn's `relu` backward gives 0 at 0).
    pub fn scale_by_activation_slope(grad: &mut [f32], out: &[f32], slope: f32) {
        for (g, &a) in grad.iter_mut().zip(out) {
            *g *= if a > 0.0 { 1.0 } else { slope };
        }
    }
}

crate::wide_fn! {
    /// `sums[j] = Σ_r m[r][j]`: the bias gradient of a layer from the gradient at its output.
    pub fn sum_rows(m: &[f32], sums: &mut [f32]) {
        sums.fill(0.0);
        for row in m.chunks_exact(sums.len()) {
            for (s, &g) in sums.iter_mut().zip(row) {
                *s += g;
            }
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

/// Two narrow linear layers on the same input in one pass over it (the actor's μ and log σ
/// heads): `out_a = input·W_a + b_a` and `out_b = input·W_b + b_b`, weights `[fan_in][width]`,
/// at most four columns between them. Each output is a dot product of an input row with a
/// weight column in 16-lane accumulators (`dot_rows`). Through `gemm` each head
/// packed the whole input again for its two output columns.
pub fn linear_heads(
    (out_a, out_b): (&mut [f32], &mut [f32]),
    input: &[f32],
    rows: usize,
    (w_a, b_a): (&[f32], &[f32]),
    (w_b, b_b): (&[f32], &[f32]),
    fan_in: usize,
) {
    let (na, nb) = (b_a.len(), b_b.len());
    let n = na + nb;
    assert!(n <= NARROW_OUTPUT, "linear_heads: {n} outputs");
    assert!(w_a.len() >= fan_in * na && w_b.len() >= fan_in * nb);
    assert!(input.len() >= rows * fan_in && out_a.len() >= rows * na && out_b.len() >= rows * nb);
    // The weight columns as rows of `wt`, `[n][fan_in]`.
    let mut wt = crate::kernels::scratch::Buf::uninit(n * fan_in);
    for p in 0..fan_in {
        for j in 0..na {
            wt[j * fan_in + p] = w_a[p * na + j];
        }
        for j in 0..nb {
            wt[(na + j) * fan_in + p] = w_b[p * nb + j];
        }
    }
    let mut both = crate::kernels::scratch::Buf::uninit(rows * n);
    dot_rows(&mut both, &input[..rows * fan_in], &wt, fan_in);
    for (r, o) in both.chunks_exact(n).enumerate() {
        for j in 0..na {
            out_a[r * na + j] = o[j] + b_a[j];
        }
        for j in 0..nb {
            out_b[r * nb + j] = o[na + j] + b_b[j];
        }
    }
}

/// `out[r][j] = Σ_p x[r][p]·wt[j][p]` for row-major `x` (`rows × k`) and `wt` (`n × k`,
/// `n ≤ NARROW_OUTPUT`): 16 partial sums per output (lane `p mod 16` of the first
/// `k − k mod 16` terms, added in order of `p`), added pairwise in a fixed order
/// ([`lane_sum`]), then the remaining terms in order. The AVX-512 build keeps every partial
/// sum in one register and computes the same additions, so both builds give the same bits
/// (`dot_rows_builds_agree_bit_for_bit`); LLVM vectorised the plain loop 4 lanes wide only.
fn dot_rows(out: &mut [f32], x: &[f32], wt: &[f32], k: usize) {
    let n = wt.len() / k;
    assert!(n <= NARROW_OUTPUT && out.len() * k == x.len() * n);
    #[cfg(target_arch = "x86_64")]
    if crate::kernels::simd::wide() {
        // SAFETY: `wide()` checked at run time that this CPU has AVX-512F.
        unsafe { dot_rows_avx512(out, x, wt, k) };
        return;
    }
    dot_rows_plain(out, x, wt, k);
}

/// The 16-lane partial sums of [`dot_rows`] added pairwise: lanes l and l + 8, then l and
/// l + 4, then (0 + 2) + (1 + 3).
#[inline(always)]
fn lane_sum(acc: &[f32; 16]) -> f32 {
    let mut h8 = [0.0f32; 8];
    for l in 0..8 {
        h8[l] = acc[l] + acc[l + 8];
    }
    let mut h4 = [0.0f32; 4];
    for l in 0..4 {
        h4[l] = h8[l] + h8[l + 4];
    }
    (h4[0] + h4[2]) + (h4[1] + h4[3])
}

/// [`dot_rows`] in plain Rust (the baseline build, and the reference of the AVX-512 one).
fn dot_rows_plain(out: &mut [f32], x: &[f32], wt: &[f32], k: usize) {
    let n = wt.len() / k;
    let body = k - k % 16;
    for (o_row, x_row) in out.chunks_exact_mut(n).zip(x.chunks_exact(k)) {
        for (o, w) in o_row.iter_mut().zip(wt.chunks_exact(k)) {
            let mut acc = [0.0f32; 16];
            for (xs, ws) in x_row[..body]
                .chunks_exact(16)
                .zip(w[..body].chunks_exact(16))
            {
                for l in 0..16 {
                    acc[l] += xs[l] * ws[l];
                }
            }
            let mut sum = lane_sum(&acc);
            for p in body..k {
                sum += x_row[p] * w[p];
            }
            *o = sum;
        }
    }
}

/// [`dot_rows`] with each output's 16 partial sums in a 512-bit register and up to
/// [`NARROW_OUTPUT`] outputs of a row in flight at once. Multiplies and adds are separate
/// instructions (no fused multiply-add), as in [`dot_rows_plain`].
///
/// # Safety
/// The CPU must have AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn dot_rows_avx512(out: &mut [f32], x: &[f32], wt: &[f32], k: usize) {
    use std::arch::x86_64::{_mm512_add_ps, _mm512_loadu_ps, _mm512_mul_ps, _mm512_setzero_ps};
    let n = wt.len() / k;
    let body = k - k % 16;
    for (o_row, x_row) in out.chunks_exact_mut(n).zip(x.chunks_exact(k)) {
        let mut acc = [_mm512_setzero_ps(); NARROW_OUTPUT];
        for c in (0..body).step_by(16) {
            // SAFETY: c + 16 ≤ body ≤ k = x_row.len(), and every row of `wt` holds k values.
            let xs = unsafe { _mm512_loadu_ps(x_row.as_ptr().add(c)) };
            for (j, a) in acc.iter_mut().enumerate().take(n) {
                let ws = unsafe { _mm512_loadu_ps(wt.as_ptr().add(j * k + c)) };
                *a = _mm512_add_ps(*a, _mm512_mul_ps(xs, ws));
            }
        }
        for (j, o) in o_row.iter_mut().enumerate() {
            let w = &wt[j * k..(j + 1) * k];
            let mut sum = lane_sum_avx512(acc[j]);
            for p in body..k {
                sum += x_row[p] * w[p];
            }
            *o = sum;
        }
    }
}

/// [`lane_sum`] of a register's 16 lanes with shuffles: the same additions in the same order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn lane_sum_avx512(a: std::arch::x86_64::__m512) -> f32 {
    use std::arch::x86_64::{
        _mm512_add_ps, _mm512_castps512_ps128, _mm512_shuffle_f32x4, _mm_add_ps, _mm_add_ss,
        _mm_cvtss_f32, _mm_movehl_ps, _mm_shuffle_ps,
    };
    // Lanes l + 8 onto l (128-bit blocks 2, 3 onto 0, 1), then l + 4 onto l (block 1 onto 0).
    let h8 = _mm512_add_ps(a, _mm512_shuffle_f32x4::<0b11_10_11_10>(a, a));
    let h4 = _mm512_add_ps(h8, _mm512_shuffle_f32x4::<0b01_01_01_01>(h8, h8));
    let v = _mm512_castps512_ps128(h4);
    // (h4[0] + h4[2]), (h4[1] + h4[3]), then their sum.
    let t = _mm_add_ps(v, _mm_movehl_ps(v, v));
    _mm_cvtss_f32(_mm_add_ss(t, _mm_shuffle_ps::<0b01>(t, t)))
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

    /// Both heads against a plain f64 loop, for fan-ins with and without a 16-lane tail, and
    /// nothing written past either output.
    #[test]
    fn linear_heads_match_plain_layers() {
        for (rows, fan_in, na, nb) in [(5, 128, 2, 2), (3, 37, 2, 2), (4, 16, 1, 3), (2, 7, 2, 1)] {
            let x: Vec<f32> = (0..rows * fan_in)
                .map(|i| (i as f32 * 0.37).sin())
                .collect();
            let wa: Vec<f32> = (0..fan_in * na).map(|i| (i as f32 * 0.91).cos()).collect();
            let wb: Vec<f32> = (0..fan_in * nb).map(|i| (i as f32 * 0.53).sin()).collect();
            let (ba, bb): (Vec<f32>, Vec<f32>) = (
                (0..na).map(|j| j as f32 - 0.5).collect(),
                (0..nb).map(|j| 0.25 * j as f32).collect(),
            );
            let mut oa = vec![7.0f32; rows * na + 2];
            let mut ob = vec![7.0f32; rows * nb + 2];
            linear_heads((&mut oa, &mut ob), &x, rows, (&wa, &ba), (&wb, &bb), fan_in);
            for (out, w, b, n) in [(&oa, &wa, &ba, na), (&ob, &wb, &bb, nb)] {
                for r in 0..rows {
                    for j in 0..n {
                        let want = b[j] as f64
                            + (0..fan_in)
                                .map(|p| x[r * fan_in + p] as f64 * w[p * n + j] as f64)
                                .sum::<f64>();
                        let got = out[r * n + j] as f64;
                        assert!(
                            (got - want).abs() < 1e-5,
                            "{rows}x{fan_in} {r},{j}: {got} vs {want}"
                        );
                    }
                }
                assert_eq!(&out[rows * n..], &[7.0, 7.0]);
            }
        }
    }

    /// The AVX-512 build of the heads' dot products equals the plain one bit for bit (where
    /// this CPU has it, whatever `HOST_TRAINER_NO_WIDE` says; SKIPPED elsewhere), with and
    /// without a tail past the 16-lane chunks.
    #[test]
    fn dot_rows_builds_agree_bit_for_bit() {
        if !crate::kernels::simd::tests::cpu_has_wide_build("dot_rows_builds_agree_bit_for_bit") {
            return;
        }
        for (rows, k, n) in [(9, 128, 4), (5, 37, 3), (3, 16, 1), (4, 7, 2)] {
            let x: Vec<f32> = (0..rows * k)
                .map(|i| (i as f32 * 0.37).sin() * 3.0)
                .collect();
            let wt: Vec<f32> = (0..n * k).map(|i| (i as f32 * 0.91).cos()).collect();
            let (mut a, mut b) = (vec![0.0f32; rows * n], vec![0.0f32; rows * n]);
            // SAFETY: `cpu_has_wide_build` checked for AVX-512F.
            #[cfg(target_arch = "x86_64")]
            unsafe {
                dot_rows_avx512(&mut a, &x, &wt, k)
            };
            dot_rows_plain(&mut b, &x, &wt, k);
            for (p, q) in a.iter().zip(&b) {
                assert_eq!(p.to_bits(), q.to_bits(), "{rows}x{k}x{n}");
            }
        }
    }

    /// Every layout combination of the product against a plain triple loop, with accumulation,
    /// on shapes that take each path: `gemm` with a row-major output, a narrow output (one and
    /// several columns) through the column-major temporary, and a tiny inner dimension.
    #[test]
    fn matmul_matches_triple_loop_in_every_layout() {
        let shapes = [
            (6, 7, 9),
            (33, 20, 19),
            (3, 7, 4),
            (5, 7, 3),
            (17, 6, 2),
            (9, 7, 1),
            (6, 3, 9),
            (4, 1, 5),
            (2, 4, 1),
        ];
        for (m, k, n) in shapes {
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
                        // Values past `m·n` must stay as they were.
                        let mut c = vec![1.5f32; m * n + 3];
                        matmul(&mut c, &a, sa, &b, sb, (m, k, n), accumulate);
                        for i in 0..m {
                            for j in 0..n {
                                let mut want: f64 = if accumulate { 1.5 } else { 0.0 };
                                for p in 0..k {
                                    want += at(i, p, sa) as f64 * bt(p, j, sb) as f64;
                                }
                                let got = c[i * n + j] as f64;
                                assert!(
                                    (got - want).abs() < 1e-5,
                                    "{m}x{k}x{n} {sa:?} {sb:?} {accumulate}: {got} vs {want}"
                                );
                            }
                        }
                        assert_eq!(c[m * n..], [1.5; 3], "{m}x{k}x{n} wrote past its output");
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
