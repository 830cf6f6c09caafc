// Exact Euclidean distance transform (Meijster, Roerdink, Hesselink 2000) and the IVVI
// distance-emphasis lookup: the GPU side of src/distance.rs, mirrored by
// cpu-reference/src/distance.rs. Integers only: squared distances, floor division.

struct Params {
    width: u32,      // pixels
    height: u32,     // pixels
    stride: u32,     // words per row of the u8 input
    inf: i32,        // larger than any distance: width + height
    n: u32,          // emphasis: entries of the table; threshold: the threshold; chamfer: the pass
    out_stride: u32, // words per row of the u8 output (lookup)
    _p0: u32,
    _p1: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> g: array<i32>;
@group(0) @binding(3) var<storage, read> g_in: array<i32>;
@group(0) @binding(4) var<storage, read_write> dist: array<u32>;
@group(0) @binding(5) var<storage, read_write> s_buf: array<i32>;
@group(0) @binding(6) var<storage, read_write> t_buf: array<i32>;
@group(0) @binding(7) var<storage, read> lut: array<u32>;
@group(0) @binding(8) var<storage, read_write> dst: array<u32>;

const FAR: u32 = 0xffffffffu;

#import dispatch

fn edge(x: u32, y: u32) -> bool {
    return ((src[y * P.stride + (x >> 2u)] >> ((x & 3u) * 8u)) & 255u) != 0u;
}

// Column pass: one invocation a column, distance along it to the nearest non-zero pixel.
@compute @workgroup_size(64, 1, 1)
fn columns(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let x = linear(gid, nwg);
    if (x >= P.width) {
        return;
    }
    var d = P.inf;
    for (var y = 0u; y < P.height; y++) {
        if (edge(x, y)) {
            d = 0;
        } else {
            d = min(d + 1, P.inf);
        }
        g[y * P.width + x] = d;
    }
    for (var y = i32(P.height) - 2; y >= 0; y--) {
        let i = u32(y) * P.width + x;
        let below = g[i + P.width];
        if (below + 1 < g[i]) {
            g[i] = below + 1;
        }
    }
}

fn floor_div(a: i32, b: i32) -> i32 {
    if (a >= 0) {
        return a / b;
    }
    return -((-a + b - 1) / b);
}

fn gv(row: u32, i: i32) -> i32 {
    return g_in[row + u32(i)];
}

fn fx(row: u32, x: i32, i: i32) -> i32 {
    let gi = gv(row, i);
    return (x - i) * (x - i) + gi * gi;
}

// Row pass: one invocation a row, the lower envelope of parabolas (scratch s, t per row).
@compute @workgroup_size(64, 1, 1)
fn rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let y = linear(gid, nwg);
    if (y >= P.height) {
        return;
    }
    let row = y * P.width;
    let w = i32(runtime_bound(P.width, gid));
    var q = 0;
    s_buf[row] = 0;
    t_buf[row] = 0;
    for (var u = 1; u < w; u++) {
        loop {
            if (q < 0) {
                break;
            }
            let tq = t_buf[row + u32(q)];
            if (fx(row, tq, s_buf[row + u32(q)]) <= fx(row, tq, u)) {
                break;
            }
            q -= 1;
        }
        if (q < 0) {
            q = 0;
            s_buf[row] = u;
        } else {
            let sq = s_buf[row + u32(q)];
            let gu = gv(row, u);
            let gs = gv(row, sq);
            let wv = 1 + floor_div(u * u - sq * sq + gu * gu - gs * gs, 2 * (u - sq));
            if (wv < w) {
                q += 1;
                s_buf[row + u32(q)] = u;
                t_buf[row + u32(q)] = wv;
            }
        }
    }
    for (var u = w - 1; u >= 0; u--) {
        let d = fx(row, u, s_buf[row + u32(q)]);
        dist[row + u32(u)] = select(u32(d), FAR, d >= P.inf * P.inf);
        if (u == t_buf[row + u32(q)]) {
            q -= 1;
        }
    }
}

// Emphasis lookup: squared distances (u32) to u8 through the host-built table.
@group(0) @binding(9) var<storage, read> dist_in: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn emphasis(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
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
            let d = dist_in[y * P.width + x];
            var v = 0u;
            if (d < P.n) {
                v = lut[d];
            }
            word = word | (v << (8u * k));
        }
    }
    dst[y * P.out_stride + wx] = word;
}

// Edge mask of one gradient component: 255 where |response| > threshold (response: i16, two a
// word, in resp; threshold in P.n). One invocation per output word.
@group(0) @binding(10) var<storage, read> resp: array<u32>;

@compute @workgroup_size(64, 1, 1)
fn threshold_abs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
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
            let w = resp[y * P.stride + (x >> 1u)];
            let g = i32(((w >> ((x & 1u) * 16u)) & 0xffffu) << 16u) >> 16u;
            if (abs(g) > i32(P.n)) {
                word = word | (255u << (8u * k));
            }
        }
    }
    dst[y * P.out_stride + wx] = word;
}

// 3-4 chamfer distance: four 1-D passes (rows, columns, diagonals, anti-diagonals) of
// d[i] = min(d[i], d[i-1] + w) forwards then backwards, one invocation a line, in place on cd.
@group(0) @binding(11) var<storage, read_write> cd: array<u32>;

const CHAMFER_INF: u32 = 1073741824u;

fn relax(i: u32, prev: u32, w: u32) -> u32 {
    let v = min(cd[i], min(prev + w, CHAMFER_INF));
    cd[i] = v;
    return v;
}

// Line `line` of pass `P.n` (0 rows, 1 columns, 2 diagonals, 3 anti-diagonals): its
// first cell and step, and its length.
fn line_geometry(line: u32) -> vec4<u32> {
    let w = P.width;
    let h = P.height;
    switch P.n {
        case 0u: {
            return vec4<u32>(line * w, 1u, w, 3u);
        }
        case 1u: {
            return vec4<u32>(line, w, h, 3u);
        }
        case 2u: {
            var x0 = 0u;
            var y0 = 0u;
            if (line >= h - 1u) {
                x0 = line - (h - 1u);
            } else {
                y0 = h - 1u - line;
            }
            return vec4<u32>(y0 * w + x0, w + 1u, min(w - x0, h - y0), 4u);
        }
        default: {
            var ax = w - 1u;
            var ay = 0u;
            if (line < w) {
                ax = line;
            } else {
                ay = line - (w - 1u);
            }
            return vec4<u32>(ay * w + ax, w - 1u, min(ax + 1u, h - ay), 4u);
        }
    }
}

@compute @workgroup_size(64, 1, 1)
fn chamfer_init(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    cd[p] = select(CHAMFER_INF, 0u, edge(p % P.width, p / P.width));
}

@compute @workgroup_size(64, 1, 1)
fn chamfer_pass(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let line = linear(gid, nwg);
    let lines = select(select(P.width + P.height - 1u, P.width, P.n == 1u), P.height, P.n == 0u);
    if (line >= lines) {
        return;
    }
    let g = line_geometry(line);
    var prev = CHAMFER_INF;
    for (var t = 0u; t < g.z; t++) {
        prev = relax(g.x + t * g.y, prev, g.w);
    }
    prev = CHAMFER_INF;
    for (var t = g.z; t > 0u; t--) {
        prev = relax(g.x + (t - 1u) * g.y, prev, g.w);
    }
}

@compute @workgroup_size(64, 1, 1)
fn chamfer_final(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    if (cd[p] >= CHAMFER_INF) {
        cd[p] = FAR;
    }
}
