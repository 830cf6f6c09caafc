// Separable integer filters (Gaussian blur, pyrDown, Sobel) and gradient magnitudes: the GPU
// side of src/filter.rs, mirrored by cpu-reference/src/filter.rs.
//
// Layouts: u8 images pack 4 pixels a word, 16-bit images 2, 32-bit images 1, little-endian,
// each row starting on a word. All arithmetic is i32/u32; the row pass is exact and the column
// pass rounds once, so results equal the CPU reference (and OpenCV) bit for bit.

struct Params {
    in_w: u32,      // input width, pixels
    in_h: u32,      // input height, pixels
    in_stride: u32, // input words per row
    out_w: u32,     // output width, pixels
    out_h: u32,     // output height, pixels
    out_stride: u32,// output words per row
    ntaps: u32,     // taps (odd, <= 8)
    step: u32,      // 1, or 2 for decimation
    border: u32,    // 0 = reflect-101, 1 = replicate
    signed_in: u32, // column pass: 16-bit input is signed
    mode: u32,      // column pass: 0 = u8 out, 1 = i16 out; magnitude: 0 L1, 1 L2, 2 L2 squared
    round: u32,     // column pass, u8 out: added before the shift
    shift: u32,     // column pass, u8 out: right shift
    _p0: u32,
    _p1: u32,
    _p2: u32,
    taps: array<vec4<i32>, 2>,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read> aux: array<u32>;

const ROWS: u32 = 8u;

#import dispatch

fn tap(k: u32) -> i32 {
    return P.taps[k >> 2u][k & 3u];
}

// Maps i into 0..n (n >= 1): reflect-101 (repeated for short images) or replicate.
fn border_index(i: i32, n: i32) -> u32 {
    if (i >= 0 && i < n) {
        return u32(i);
    }
    if (P.border == 1u) {
        return u32(clamp(i, 0, n - 1));
    }
    if (n == 1) {
        return 0u;
    }
    var j = i;
    loop {
        if (j < 0) {
            j = -j;
        } else if (j >= n) {
            j = 2 * (n - 1) - j;
        } else {
            break;
        }
    }
    return u32(j);
}

fn load_u8(x: u32, y: u32) -> i32 {
    return i32((src[y * P.in_stride + (x >> 2u)] >> ((x & 3u) * 8u)) & 255u);
}

fn lane16(w: u32, x: u32) -> i32 {
    let v = (w >> ((x & 1u) * 16u)) & 0xffffu;
    if (P.signed_in == 1u) {
        return i32(v << 16u) >> 16u;
    }
    return i32(v);
}

fn load16(x: u32, y: u32) -> i32 {
    return lane16(src[y * P.in_stride + (x >> 1u)], x);
}

fn load16_aux(x: u32, y: u32) -> i32 {
    return lane16(aux[y * P.in_stride + (x >> 1u)], x);
}

// Pixels s .. s + 3 of u8 row y as a vector, the border applied outside the row.
fn row_window(y: u32, s: i32) -> vec4<i32> {
    if (s >= 0 && s + 3 < i32(P.in_w)) {
        let q = y * P.in_stride + (u32(s) >> 2u);
        let sh = (u32(s) & 3u) * 8u;
        var w = src[q];
        if (sh != 0u) {
            w = (w >> sh) | (src[q + 1u] << (32u - sh));
        }
        return vec4<i32>(unpack4xU8(w));
    }
    let n = i32(P.in_w);
    return vec4<i32>(
        load_u8(border_index(s, n), y),
        load_u8(border_index(s + 1, n), y),
        load_u8(border_index(s + 2, n), y),
        load_u8(border_index(s + 3, n), y)
    );
}

fn pack16(a: i32, b: i32) -> u32 {
    return (u32(a) & 0xffffu) | (u32(b) << 16u);
}

// Row pass without decimation: 4 outputs an invocation as one vector, ROWS rows.
@compute @workgroup_size(64, 1, 1)
fn rows4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let quads = (P.out_w + 3u) / 4u;
    let q = inv % quads;
    let y0 = (inv / quads) * ROWS;
    if (y0 >= P.in_h) {
        return;
    }
    let base = i32(4u * q) - i32(P.ntaps / 2u);
    for (var y = y0; y < min(y0 + ROWS, P.in_h); y++) {
        var acc = vec4<i32>(0);
        for (var t = 0u; t < P.ntaps; t++) {
            acc += tap(t) * row_window(y, base + i32(t));
        }
        let o = y * P.out_stride + 2u * q;
        dst[o] = pack16(acc.x, acc.y);
        if (2u * q + 1u < P.out_stride) {
            dst[o + 1u] = pack16(acc.z, acc.w);
        }
    }
}

// Four 16-bit pixels 4q .. 4q + 3 of row y.
fn quad16(q: u32, y: u32) -> vec4<i32> {
    let i = y * P.in_stride + 2u * q;
    let a = src[i];
    var b = 0u;
    if (2u * q + 1u < P.in_stride) {
        b = src[i + 1u];
    }
    return vec4<i32>(lane16(a, 0u), lane16(a, 1u), lane16(b, 0u), lane16(b, 1u));
}

// Column pass without decimation: 4 outputs an invocation, ROWS rows; u8 or i16 out.
@compute @workgroup_size(64, 1, 1)
fn cols4(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let quads = (P.out_w + 3u) / 4u;
    let q = inv % quads;
    let y0 = (inv / quads) * ROWS;
    if (y0 >= P.out_h) {
        return;
    }
    let r = i32(P.ntaps / 2u);
    for (var y = y0; y < min(y0 + ROWS, P.out_h); y++) {
        var acc = vec4<i32>(0);
        for (var t = 0u; t < P.ntaps; t++) {
            acc += tap(t) * quad16(q, border_index(i32(y + t) - r, i32(P.in_h)));
        }
        if (P.mode == 0u) {
            let v = clamp((acc + vec4<i32>(i32(P.round))) >> vec4<u32>(P.shift), vec4<i32>(0), vec4<i32>(255));
            dst[y * P.out_stride + q] = pack4xU8(vec4<u32>(v));
        } else {
            let o = y * P.out_stride + 2u * q;
            dst[o] = pack16(acc.x, acc.y);
            if (2u * q + 1u < P.out_stride) {
                dst[o + 1u] = pack16(acc.z, acc.w);
            }
        }
    }
}

// Row pass: u8 -> 16-bit, out(x, y) = sum_t taps[t] * in(b(step * x + t - r), y).
// One invocation makes one output word (2 pixels) on ROWS rows.
@compute @workgroup_size(64, 1, 1)
fn sep_rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.out_stride;
    let y0 = (inv / P.out_stride) * ROWS;
    if (y0 >= P.in_h) {
        return;
    }
    let r = i32(P.ntaps / 2u);
    for (var y = y0; y < min(y0 + ROWS, P.in_h); y++) {
        var word = 0u;
        for (var k = 0u; k < 2u; k++) {
            let x = wx * 2u + k;
            if (x < P.out_w) {
                var acc = 0;
                for (var t = 0u; t < P.ntaps; t++) {
                    let sx = border_index(i32(P.step * x + t) - r, i32(P.in_w));
                    acc += tap(t) * load_u8(sx, y);
                }
                word = word | ((u32(acc) & 0xffffu) << (16u * k));
            }
        }
        dst[y * P.out_stride + wx] = word;
    }
}

// Column pass: 16-bit -> u8 ((sum + round) >> shift, clamped) or i16 (the sum).
// One invocation makes one output word (4 or 2 pixels) on ROWS rows.
@compute @workgroup_size(64, 1, 1)
fn sep_cols(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let per = select(2u, 4u, P.mode == 0u);
    let wx = inv % P.out_stride;
    let y0 = (inv / P.out_stride) * ROWS;
    if (y0 >= P.out_h) {
        return;
    }
    let r = i32(P.ntaps / 2u);
    for (var y = y0; y < min(y0 + ROWS, P.out_h); y++) {
        var word = 0u;
        for (var k = 0u; k < per; k++) {
            let x = wx * per + k;
            if (x < P.out_w) {
                var acc = 0;
                for (var t = 0u; t < P.ntaps; t++) {
                    let sy = border_index(i32(P.step * y + t) - r, i32(P.in_h));
                    acc += tap(t) * load16(x, sy);
                }
                if (P.mode == 0u) {
                    let v = clamp((acc + i32(P.round)) >> P.shift, 0, 255);
                    word = word | (u32(v) << (8u * k));
                } else {
                    word = word | ((u32(acc) & 0xffffu) << (16u * k));
                }
            }
        }
        dst[y * P.out_stride + wx] = word;
    }
}

// floor(sqrt(v)), exact.
fn isqrt(v: u32) -> u32 {
    var rem = v;
    var root = 0u;
    var bit = 1u << 30u;
    while (bit > rem) {
        bit = bit >> 2u;
    }
    while (bit != 0u) {
        if (rem >= root + bit) {
            rem = rem - (root + bit);
            root = (root >> 1u) + bit;
        } else {
            root = root >> 1u;
        }
        bit = bit >> 2u;
    }
    return root;
}

// Gradient magnitude from gx (src) and gy (aux), both i16: mode 0 |gx|+|gy| (u16),
// 1 floor(sqrt(gx²+gy²)) (u16), 2 gx²+gy² (u32). One invocation per output word, ROWS rows.
@compute @workgroup_size(64, 1, 1)
fn magnitude(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let per = select(2u, 1u, P.mode == 2u);
    let wx = inv % P.out_stride;
    let y0 = (inv / P.out_stride) * ROWS;
    if (y0 >= P.in_h) {
        return;
    }
    for (var y = y0; y < min(y0 + ROWS, P.in_h); y++) {
        var word = 0u;
        for (var k = 0u; k < per; k++) {
            let x = wx * per + k;
            if (x < P.in_w) {
                let a = load16(x, y);
                let b = load16_aux(x, y);
                var m: u32;
                if (P.mode == 0u) {
                    m = u32(abs(a) + abs(b));
                } else {
                    m = u32(a * a + b * b);
                    if (P.mode == 1u) {
                        m = isqrt(m);
                    }
                }
                if (per == 2u) {
                    word = word | ((m & 0xffffu) << (16u * k));
                } else {
                    word = m;
                }
            }
        }
        dst[y * P.out_stride + wx] = word;
    }
}
