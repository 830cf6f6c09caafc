// Remapping with fixed-point maps: the GPU side of src/remap.rs, mirrored by
// cpu-reference/src/remap.rs. The map holds, per output pixel, the source position in 1/32 px
// (two i32); bilinear weights are products of the 1/32 fractions, so the arithmetic is integer
// and equals OpenCV's INTER_LINEAR table.

struct Params {
    src_w: u32,      // source width, pixels
    src_h: u32,      // source height, pixels
    src_stride: u32, // source words per row (u8, 4 a word)
    out_w: u32,      // output width, pixels
    out_h: u32,      // output height, pixels
    out_stride: u32, // output words per row
    interp: u32,     // 0 nearest, 1 bilinear
    border: u32,     // 0 constant, 1 replicate
    value: u32,      // constant border value
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read> map: array<i32>;

#import dispatch

fn sample(x: i32, y: i32) -> u32 {
    var xx = x;
    var yy = y;
    if (x < 0 || y < 0 || x >= i32(P.src_w) || y >= i32(P.src_h)) {
        if (P.border == 0u) {
            return P.value;
        }
        xx = clamp(x, 0, i32(P.src_w) - 1);
        yy = clamp(y, 0, i32(P.src_h) - 1);
    }
    let ux = u32(xx);
    return (src[u32(yy) * P.src_stride + (ux >> 2u)] >> ((ux & 3u) * 8u)) & 255u;
}

fn remap_pixel(x32: i32, y32: i32) -> u32 {
    if (P.interp == 0u) {
        return sample((x32 + 16) >> 5u, (y32 + 16) >> 5u);
    }
    let xi = x32 >> 5u;
    let yi = y32 >> 5u;
    let fx = u32(x32 & 31);
    let fy = u32(y32 & 31);
    let s = (32u - fx) * (32u - fy) * sample(xi, yi)
        + fx * (32u - fy) * sample(xi + 1, yi)
        + (32u - fx) * fy * sample(xi, yi + 1)
        + fx * fy * sample(xi + 1, yi + 1);
    return (s + 512u) >> 10u;
}

// One invocation per output word (4 pixels).
@compute @workgroup_size(64, 1, 1)
fn remap(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.out_stride;
    let y = inv / P.out_stride;
    if (y >= P.out_h) {
        return;
    }
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.out_w) {
            let p = 2u * (y * P.out_w + x);
            word = word | (remap_pixel(map[p], map[p + 1u]) << (8u * k));
        }
    }
    dst[y * P.out_stride + wx] = word;
}
