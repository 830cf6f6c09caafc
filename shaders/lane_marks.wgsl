// Lane marks in a bird's-eye view: per row, the dark-bright-dark bands whose width lies in a
// window, between Canny-like borders of the horizontal derivative (row-local extrema at or
// beyond the threshold). One invocation a row, scanning left to right. The GPU side of
// src/lane_marks.rs, mirrored by cpu-reference/src/lane_marks.rs (see its module docs for
// the definition). Integers only.

struct Params {
    width: u32,      // pixels
    height: u32,     // pixels
    gx_stride: u32,  // words per row of gx (i16, 2 a word)
    out_stride: u32, // words per row of out (u8, 4 a word)
    threshold: i32,  // least |gx| of a border
    min_width: u32,  // narrowest band, pixels between its borders
    max_width: u32,  // widest band
    _pad: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> gx: array<u32>;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

#import dispatch

fn g(y: u32, x: u32) -> i32 {
    let w = gx[y * P.gx_stride + (x >> 1u)];
    return (i32(w << (16u - (x & 1u) * 16u))) >> 16u;
}

// 1 rising, -1 falling, 0 none (the CPU's border_at).
fn border_at(y: u32, x: u32) -> i32 {
    let v = g(y, x);
    let has_l = x > 0u;
    let has_r = x + 1u < P.width;
    var l = 0;
    var r = 0;
    if (has_l) {
        l = g(y, x - 1u);
    }
    if (has_r) {
        r = g(y, x + 1u);
    }
    if (v >= P.threshold && (!has_l || v > l) && (!has_r || v >= r)) {
        return 1;
    }
    if (v <= -P.threshold && (!has_l || v < l) && (!has_r || v <= r)) {
        return -1;
    }
    return 0;
}

fn mark(y: u32, l: u32, r: u32) {
    for (var x = l; x <= r; x++) {
        let i = y * P.out_stride + (x >> 2u);
        out[i] = out[i] | (255u << ((x & 3u) * 8u));
    }
}

@compute @workgroup_size(64, 1, 1)
fn marks(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let y = linear(gid, nwg);
    if (y >= P.height) {
        return;
    }
    // Loop bounds hidden from lavapipe's uniform inlining (`runtime_bound`): at widths of a
    // few pixels it recompiled this shader at every dispatch (2 ms against 0.1).
    let stride = runtime_bound(P.out_stride, gid);
    for (var k = 0u; k < stride; k++) {
        out[y * P.out_stride + k] = 0u;
    }
    var open = false;
    var l = 0u;
    let width = runtime_bound(P.width, gid);
    for (var x = 0u; x < width; x++) {
        let b = border_at(y, x);
        if (b == 1) {
            open = true;
            l = x;
        } else if (b == -1 && open) {
            let w = x - l;
            if (w >= P.min_width) {
                if (w <= P.max_width) {
                    mark(y, l, x);
                }
                open = false;
            }
        }
    }
}
