// Symmetry accumulators (IVVI): pairs of selected edge pixels on a row vote, with integer
// atomics, for the axis between them (index xi + xj); then the column histogram over a row
// range. The GPU side of src/symmetry.rs, mirrored by cpu-reference/src/symmetry.rs.

struct Params {
    width: u32,    // pixels
    height: u32,   // pixels
    stride: u32,   // words per row of gv, gh (i16, 2 a word)
    code: u32,     // selection: 0 vertical, 1 horizontal, 2 vehicle Sv, 3 vehicle Sh, 4 mirror
    tv: i32,       // threshold on |gv|
    th: i32,       // threshold on |gh|
    d_min: u32,    // pairs must be more than d_min apart
    d_max: u32,    // and less than d_max
    y0: u32,       // histogram rows y0 .. y1
    y1: u32,
    _p0: u32,
    _p1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> gv: array<u32>;
@group(0) @binding(2) var<storage, read> gh: array<u32>;
@group(0) @binding(3) var<storage, read_write> acc: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read> acc_in: array<u32>;
@group(0) @binding(5) var<storage, read_write> hist: array<u32>;

#import dispatch

fn lane(w: u32, x: u32) -> i32 {
    return i32(((w >> ((x & 1u) * 16u)) & 0xffffu) << 16u) >> 16u;
}

fn selected(x: u32, y: u32) -> bool {
    let i = y * P.stride + (x >> 1u);
    let v = abs(lane(gv[i], x));
    let h = abs(lane(gh[i], x));
    switch P.code {
        case 0u, 4u: {
            return v > P.tv;
        }
        case 1u: {
            return h > P.th;
        }
        case 2u: {
            return v > P.tv && h <= P.th;
        }
        default: {
            return h > P.th && v <= P.tv;
        }
    }
}

// The sign of gv at a pixel (mirror mode: a pair votes only with opposite signs).
fn negative(x: u32, y: u32) -> bool {
    return lane(gv[y * P.stride + (x >> 1u)], x) < 0;
}

// One invocation a pixel xi: votes with every selected xj = xi - d, d_min < d < d_max.
// In mirror mode (4) only pairs whose gv have opposite signs vote.
@compute @workgroup_size(64, 1, 1)
fn vote(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    let xi = p % P.width;
    let y = p / P.width;
    if (!selected(xi, y)) {
        return;
    }
    let row = y * (2u * P.width - 1u);
    let mirror = P.code == 4u;
    let ni = negative(xi, y);
    for (var d = P.d_min + 1u; d < P.d_max && d <= xi; d++) {
        if (selected(xi - d, y) && (!mirror || negative(xi - d, y) != ni)) {
            atomicAdd(&acc[row + 2u * xi - d], 1u);
        }
    }
}

// One invocation an axis index k: the votes over rows y0 .. y1 and the first and last row
// that voted (hist[3k], hist[3k + 1], hist[3k + 2]; 0xffffffff, 0 where none did).
@compute @workgroup_size(64, 1, 1)
fn histogram(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let k = linear(gid, nwg);
    let aw = 2u * P.width - 1u;
    if (k >= aw) {
        return;
    }
    var s = 0u;
    var lo = 0xffffffffu;
    var hi = 0u;
    for (var y = P.y0; y < P.y1; y++) {
        let v = acc_in[y * aw + k];
        if (v > 0u) {
            s += v;
            lo = min(lo, y);
            hi = max(hi, y);
        }
    }
    hist[3u * k] = s;
    hist[3u * k + 1u] = lo;
    hist[3u * k + 2u] = hi;
}
