// Grayscale morphology on u8 images: the GPU side of src/morphology.rs, mirrored by
// cpu-reference/src/morphology.rs.
//
// Image layout: u8 pixels packed 4 to a u32, little-endian (pixel x of row y is byte x % 4 of
// word y * stride + x / 4). Bytes past the width in a row's last word are padding: kernels never
// read them as pixels.
//
// Border rule: pixels outside the image are skipped (the identity of the extremum stands in),
// which is OpenCV's default border for erode/dilate. Min and max are exact, so the result does
// not depend on the schedule.

struct Params {
    width: u32,   // pixels
    height: u32,  // pixels
    stride: u32,  // words per row
    op: u32,      // 0 = min, 1 = max
    a: u32,       // left / up extent, or the cross distance n
    b: u32,       // right / down extent
    use_aux: u32, // 1: also take the extremum with `aux`
    dst_stride: u32, // words per row of dst (transpose only)
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read> aux: array<u32>;

fn identity1() -> u32 {
    return select(255u, 0u, P.op == 1u);
}

fn identity4() -> u32 {
    return select(0xffffffffu, 0u, P.op == 1u);
}

fn ext1(x: u32, y: u32) -> u32 {
    return select(min(x, y), max(x, y), P.op == 1u);
}

// Per-byte extremum of two packed words, SWAR: bit 7 of each byte of `ge` is x >= y.
fn ext4(x: u32, y: u32) -> u32 {
    let t = (x | 0x80808080u) - (y & 0x7f7f7f7fu);
    let ge = ((x & ~y) | (~(x ^ y) & t)) & 0x80808080u;
    let m = (ge >> 7u) * 255u;
    let hi = (x & m) | (y & ~m);
    let lo = (y & m) | (x & ~m);
    return select(lo, hi, P.op == 1u);
}

fn load_px(x: u32, y: u32) -> u32 {
    return (src[y * P.stride + (x >> 2u)] >> ((x & 3u) * 8u)) & 255u;
}

// Most kernels give one invocation a strip of ROWS rows of one word column, indexed linearly:
// fewer, fatter invocations cost less on software rasterisers and change nothing on GPUs.
const ROWS: u32 = 8u;

#import dispatch

// Word q of row y with pixels outside the row (q out of range, or padding bytes) set to the
// identity.
fn word_or_identity(y: u32, q: i32) -> u32 {
    if (q < 0 || q >= i32(P.stride)) {
        return identity4();
    }
    var w = src[y * P.stride + u32(q)];
    let rem = P.width & 3u;
    if (rem != 0u && u32(q) == P.stride - 1u) {
        let keep = (1u << (rem * 8u)) - 1u;
        w = (w & keep) | (identity4() & ~keep);
    }
    return w;
}

fn funnel(lo: u32, hi: u32, bits: u32) -> u32 {
    if (bits == 0u) {
        return lo;
    }
    return (lo >> bits) | (hi << (32u - bits));
}

// The 4 pixels s .. s + 3 of row y as one word, the identity outside the row.
fn shifted_word(y: u32, s: i32) -> u32 {
    let q = s >> 2u;
    return funnel(word_or_identity(y, q), word_or_identity(y, q + 1), u32(s & 3) * 8u);
}

// PISALA cross: each pixel and its 4 neighbours at distance exactly n = P.a (n > 0).
@compute @workgroup_size(64, 1, 1)
fn cross_n(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.stride;
    let y0 = (inv / P.stride) * ROWS;
    if (y0 >= P.height) {
        return;
    }
    let n = P.a;
    let s = i32(wx * 4u);
    for (var y = y0; y < min(y0 + ROWS, P.height); y++) {
        let i = y * P.stride + wx;
        var v = src[i];
        if (y >= n) {
            v = ext4(v, src[i - n * P.stride]);
        }
        if (y + n < P.height) {
            v = ext4(v, src[i + n * P.stride]);
        }
        v = ext4(v, shifted_word(y, s - i32(n)));
        v = ext4(v, shifted_word(y, s + i32(n)));
        dst[i] = v;
    }
}

// Row pass for windows up to 32 px: extremum over x - a ..= x + b. Each output word takes
// the extremum of n shifted copies of the row, built from two words held in registers.
@compute @workgroup_size(64, 1, 1)
fn rows_direct(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.stride;
    let y0 = (inv / P.stride) * ROWS;
    if (y0 >= P.height) {
        return;
    }
    let n = P.a + P.b + 1u;
    let s0 = i32(wx * 4u) - i32(P.a);
    for (var y = y0; y < min(y0 + ROWS, P.height); y++) {
        var q = s0 >> 2u;
        var sh = u32(s0 & 3);
        var cur = word_or_identity(y, q);
        var nxt = word_or_identity(y, q + 1);
        var r = identity4();
        for (var d = 0u; d < n; d++) {
            r = ext4(r, funnel(cur, nxt, sh * 8u));
            sh += 1u;
            if (sh == 4u) {
                sh = 0u;
                q += 1;
                cur = nxt;
                nxt = word_or_identity(y, q + 1);
            }
        }
        dst[y * P.stride + wx] = r;
    }
}

// Column pass for windows up to 8 rows: extremum over y - a ..= y + b, word by word.
@compute @workgroup_size(64, 1, 1)
fn cols_direct(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.stride;
    let y0 = (inv / P.stride) * ROWS;
    if (y0 >= P.height) {
        return;
    }
    for (var y = y0; y < min(y0 + ROWS, P.height); y++) {
        let lo = y - min(y, P.a);
        let hi = min(y + P.b, P.height - 1u);
        var r = identity4();
        for (var yy = lo; yy <= hi; yy++) {
            r = ext4(r, src[yy * P.stride + wx]);
        }
        if (P.use_aux == 1u) {
            r = ext4(r, aux[y * P.stride + wx]);
        }
        dst[y * P.stride + wx] = r;
    }
}

// Row j of the column padded with a rows of identity above and b below (row j - a).
fn padded_word(j: u32, wx: u32) -> u32 {
    if (j >= P.a && j - P.a < P.height) {
        return src[(j - P.a) * P.stride + wx];
    }
    return identity4();
}

// Column pass, van Herk/Gil-Werman, any window: an invocation makes the n = a + b + 1 output
// rows y0 .. y0 + n - 1 of one word column. Their windows span two blocks of the padded
// column, A = [y0, y0 + n) and B = [y0 + n, y0 + 2n): out(y0 + k) = ext(suffix_A(k),
// prefix_B(k - 1)). The suffixes are parked in dst, then the prefix pass finishes them:
// about 4 memory operations per output word whatever n is.
@compute @workgroup_size(64, 1, 1)
fn cols_vhgw(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let n = P.a + P.b + 1u;
    let wx = inv % P.stride;
    let y0 = (inv / P.stride) * n;
    if (y0 >= P.height) {
        return;
    }
    let cnt = min(n, P.height - y0);
    var acc = identity4();
    for (var k = n; k > 0u; k--) {
        acc = ext4(acc, padded_word(y0 + k - 1u, wx));
        if (k - 1u < cnt) {
            dst[(y0 + k - 1u) * P.stride + wx] = acc;
        }
    }
    acc = identity4();
    for (var k = 1u; k < cnt; k++) {
        acc = ext4(acc, padded_word(y0 + n + k - 1u, wx));
        let o = (y0 + k) * P.stride + wx;
        dst[o] = ext4(dst[o], acc);
    }
    if (P.use_aux == 1u) {
        for (var k = 0u; k < cnt; k++) {
            let o = (y0 + k) * P.stride + wx;
            dst[o] = ext4(dst[o], aux[o]);
        }
    }
}

// Transpose of a packed u8 image: an invocation moves one 4x4 pixel block. dst is
// height x width with P.dst_stride words per row.
@compute @workgroup_size(64, 1, 1)
fn transpose(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let bx = inv % P.stride;
    let by = inv / P.stride;
    if (4u * by >= P.height) {
        return;
    }
    var w: array<u32, 4>;
    for (var r = 0u; r < 4u; r++) {
        let y = 4u * by + r;
        w[r] = select(0u, src[y * P.stride + bx], y < P.height);
    }
    for (var c = 0u; c < 4u; c++) {
        let x = 4u * bx + c;
        if (x < P.width) {
            let sh = 8u * c;
            let t = ((w[0] >> sh) & 255u) | (((w[1] >> sh) & 255u) << 8u)
                | (((w[2] >> sh) & 255u) << 16u) | (((w[3] >> sh) & 255u) << 24u);
            dst[x * P.dst_stride + by] = t;
        }
    }
}

// dst = saturate(src - aux), per byte.
@compute @workgroup_size(64, 1, 1)
fn sub_sat(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.stride;
    let y0 = (inv / P.stride) * ROWS;
    if (y0 >= P.height) {
        return;
    }
    for (var y = y0; y < min(y0 + ROWS, P.height); y++) {
        let i = y * P.stride + wx;
        let a = src[i];
        let b = aux[i];
        // a - min(a, b) per byte: keep a where a >= b, else 0.
        let t = (a | 0x80808080u) - (b & 0x7f7f7f7fu);
        let ge = ((a & ~b) | (~(a ^ b) & t)) & 0x80808080u;
        let m = (ge >> 7u) * 255u;
        let lo = (b & m) | (a & ~m);
        dst[i] = swar_sub(a, lo);
    }
}

// Per-byte a - b modulo 256 (no borrow crosses a byte).
fn swar_sub(a: u32, b: u32) -> u32 {
    return ((a | 0x80808080u) - (b & 0x7f7f7f7fu)) ^ ((a ^ ~b) & 0x80808080u);
}
