// Colour conversions and masks: the GPU side of src/color.rs, mirrored by
// cpu-reference/src/color.rs. RGB images hold one pixel a word (0x00BBGGRR); u8 images pack
// 4 pixels a word. Integer arithmetic only; the HSV division tables come from the host.

struct Params {
    width: u32,      // pixels
    height: u32,     // pixels
    in_stride: u32,  // words per row of the input
    out_stride: u32, // words per row of the output
    lo: u32,         // in_range: lower bounds, packed like a pixel; red: hue window;
                     // channel: its index;
                     // to_hsx: 1 for HSI; mask_logic: the operation
    hi: u32,         // in_range: upper bounds; red: saturation floor; achromatic: 3 t²
    _p0: u32,
    _p1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read> aux: array<u32>; // tables, or a second mask

#import dispatch

fn rgb(x: u32, y: u32) -> vec3<i32> {
    let w = src[y * P.in_stride + x];
    return vec3<i32>(i32(w & 255u), i32((w >> 8u) & 255u), i32((w >> 16u) & 255u));
}

fn gray(p: vec3<i32>) -> u32 {
    return u32(9798 * p.x + 19235 * p.y + 3735 * p.z + 16384) >> 15u;
}

// OpenCV's 8-bit RGB -> HSV; aux holds sdiv[256] then hdiv[256] (Q12).
fn hsv(p: vec3<i32>) -> vec3<i32> {
    let r = p.x;
    let g = p.y;
    let b = p.z;
    let v = max(max(r, g), b);
    let vmin = min(min(r, g), b);
    let diff = v - vmin;
    let vr = select(0, -1, v == r);
    let vg = select(0, -1, v == g);
    let s = (diff * i32(aux[u32(v)]) + 2048) >> 12u;
    var h = (vr & (g - b)) + (~vr & ((vg & (b - r + 2 * diff)) + (~vg & (r - g + 4 * diff))));
    h = (h * i32(aux[256u + u32(diff)]) + 2048) >> 12u;
    if (h < 0) {
        h += 180;
    }
    return vec3<i32>(h, s, v);
}

fn hsi(p: vec3<i32>) -> vec3<i32> {
    let h = hsv(p).x;
    let sum = u32(p.x + p.y + p.z);
    let mn = u32(min(min(p.x, p.y), p.z));
    var s = 0u;
    if (sum > 0u) {
        s = (255u * (sum - 3u * mn) + sum / 2u) / sum;
    }
    return vec3<i32>(h, i32(s), i32((sum + 1u) / 3u));
}

fn pack3(v: vec3<i32>) -> u32 {
    return u32(v.x) | (u32(v.y) << 8u) | (u32(v.z) << 16u);
}

fn chan(w: u32, c: u32) -> i32 {
    return i32((w >> (8u * c)) & 255u);
}

// u8 output of pixel (x, y) for the per-pixel mask kernels.
fn mask_value(kind: u32, x: u32, y: u32) -> u32 {
    let p = rgb(x, y);
    switch kind {
        case 0u: {
            return gray(p);
        }
        case 1u: {
            let inside = all(vec3<i32>(chan(P.lo, 0u), chan(P.lo, 1u), chan(P.lo, 2u)) <= p)
                && all(p <= vec3<i32>(chan(P.hi, 0u), chan(P.hi, 1u), chan(P.hi, 2u)));
            return select(0u, 255u, inside);
        }
        case 2u: {
            let q = hsi(p);
            let h = u32(q.x);
            let d = min(h, 180u - min(h, 180u));
            return select(0u, u32(q.y), d <= P.lo && u32(q.y) >= P.hi);
        }
        case 4u: {
            return u32(p[P.lo]);
        }
        default: {
            let u = vec3<u32>(p);
            let sum = u.x + u.y + u.z;
            let d3 = 3u * (u.x * u.x + u.y * u.y + u.z * u.z) - sum * sum;
            return select(0u, 255u, d3 < P.hi);
        }
    }
}

fn to_u8(kind: u32, gid: vec3<u32>, nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.out_stride;
    let y = inv / P.out_stride;
    if (y >= P.height) {
        return;
    }
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width) {
            word = word | (mask_value(kind, x, y) << (8u * k));
        }
    }
    dst[y * P.out_stride + wx] = word;
}

@compute @workgroup_size(64, 1, 1)
fn to_gray(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    to_u8(0u, gid, nwg);
}

@compute @workgroup_size(64, 1, 1)
fn in_range(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    to_u8(1u, gid, nwg);
}

@compute @workgroup_size(64, 1, 1)
fn red_enhance(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    to_u8(2u, gid, nwg);
}

@compute @workgroup_size(64, 1, 1)
fn channel(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    to_u8(4u, gid, nwg);
}

@compute @workgroup_size(64, 1, 1)
fn achromatic(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    to_u8(3u, gid, nwg);
}

// RGB -> HSV (P.lo == 0) or HSI (P.lo == 1), one pixel a word.
@compute @workgroup_size(64, 1, 1)
fn to_hsx(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    let x = p % P.width;
    let y = p / P.width;
    let c = rgb(x, y);
    dst[p] = pack3(select(hsv(c), hsi(c), P.lo == 1u));
}

// u8 -> u8 through a 256-entry table (aux[v] holds table[v] in its low byte).
@compute @workgroup_size(64, 1, 1)
fn lut_gray(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.out_stride * P.height) {
        return;
    }
    let w = src[i];
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let v = (w >> (8u * k)) & 255u;
        word = word | ((aux[v] & 255u) << (8u * k));
    }
    dst[i] = word;
}

// Bitwise mask logic, word by word: P.lo = 0 and, 1 or, 2 not.
@compute @workgroup_size(64, 1, 1)
fn mask_logic(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.out_stride * P.height) {
        return;
    }
    let a = src[i];
    let b = aux[i];
    var r = ~a;
    if (P.lo == 0u) {
        r = a & b;
    } else if (P.lo == 1u) {
        r = a | b;
    }
    dst[i] = r;
}
