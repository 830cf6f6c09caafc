// Hough voting for lines: edge compaction, voting with integer atomics, peak finding. The GPU
// side of src/hough.rs, mirrored by cpu-reference/src/hough.rs. The Q12 cos/sin table comes
// from the host; the accumulator is a sum of integers, exact in any order.

struct Params {
    width: u32,       // edge image width, pixels
    height: u32,      // edge image height, pixels
    stride: u32,      // words per row of the u8 edge image
    num_theta: u32,   // angle bins
    num_rho: u32,     // rho bins
    rho_offset: i32,  // added to the signed rho bin
    seed: u32,        // subset hash seed
    subset_thr: u32,  // a pixel votes when hash <= subset_thr (if use_subset)
    use_subset: u32,  // 1: probabilistic subset
    threshold: u32,   // fewest votes of a peak
    radius: u32,      // NMS half-size, bins
    capacity: u32,    // peak list capacity
    max_groups: u32,  // most workgroups in one dispatch dimension
    n_lines: u32,     // segments: lines to walk (the room of the list when counted)
    min_len_sq: u32,  // segments: shortest kept, squared pixels
    max_gap: u32,     // segments: longest run of missing pixels inside a segment
    corridor: u32,    // segments: half-width searched across the line, pixels
    line_stride: u32, // segments: words a line in lines_in: 2 (theta, rho) or 3 (votes, theta, rho)
    counted: u32,     // segments: 1 when counters[1] (the peak finder's count) gives the lines
    _p2: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> edges: array<u32>;
@group(0) @binding(2) var<storage, read_write> points: array<u32>;
@group(0) @binding(3) var<storage, read> trig: array<i32>;
@group(0) @binding(4) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> acc: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> args: array<u32>;
@group(0) @binding(7) var<storage, read_write> peaks: array<u32>;
@group(0) @binding(8) var<storage, read> acc_in: array<u32>;
@group(0) @binding(9) var<storage, read> points_in: array<u32>;
@group(0) @binding(10) var<storage, read> lines_in: array<u32>;

const TRIG_BITS: u32 = 12u;

#import dispatch

fn point_hash(x: u32, y: u32, seed: u32) -> u32 {
    var h = (x * 0x9E3779B1u) ^ (y * 0x85EBCA77u) ^ (seed * 0xC2B2AE3Du);
    h = h ^ (h >> 16u);
    h = h * 0x7FEB352Du;
    h = h ^ (h >> 15u);
    h = h * 0x846CA68Bu;
    h = h ^ (h >> 16u);
    return h;
}

// Appends every voting pixel (x | y << 16) to `points`; counters[0] counts them. One
// invocation per edge word (4 pixels).
@compute @workgroup_size(64, 1, 1)
fn compact(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.stride;
    let y = inv / P.stride;
    if (y >= P.height) {
        return;
    }
    let w = edges[y * P.stride + wx];
    if (w == 0u) {
        return;
    }
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width && ((w >> (8u * k)) & 255u) != 0u) {
            if (P.use_subset == 0u || point_hash(x, y, P.seed) <= P.subset_thr) {
                let i = atomicAdd(&counters[0], 1u);
                points[i] = x | (y << 16u);
            }
        }
    }
}

// Indirect dispatch arguments for `vote`: one invocation per compacted point.
@compute @workgroup_size(1, 1, 1)
fn vote_args() {
    let n = atomicLoad(&counters[0]);
    let groups = (n + 63u) / 64u;
    let gx = min(groups, P.max_groups);
    args[0] = gx;
    args[1] = select(1u, (groups + gx - 1u) / max(gx, 1u), gx > 0u);
    args[2] = 1u;
}

// Every compacted point votes in every angle bin.
@compute @workgroup_size(64, 1, 1)
fn vote(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= atomicLoad(&counters[0])) {
        return;
    }
    let p = points_in[i];
    let x = i32(p & 0xffffu);
    let y = i32(p >> 16u);
    for (var n = 0u; n < P.num_theta; n++) {
        let r = ((x * trig[n] + y * trig[P.num_theta + n] + (1 << (TRIG_BITS - 1u))) >> TRIG_BITS) + P.rho_offset;
        if (r >= 0 && u32(r) < P.num_rho) {
            atomicAdd(&acc[n * P.num_rho + u32(r)], 1u);
        }
    }
}

// Local maxima at or above the threshold: (votes, theta bin, rho bin) appended to `peaks`;
// counters[1] counts them (past the capacity nothing is written; the host retries larger).
@compute @workgroup_size(64, 1, 1)
fn find_peaks(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let idx = linear(gid, nwg);
    if (idx >= P.num_theta * P.num_rho) {
        return;
    }
    let v = acc_in[idx];
    if (v < max(P.threshold, 1u)) {
        return;
    }
    let n = i32(idx / P.num_rho);
    let r = i32(idx % P.num_rho);
    let rad = i32(P.radius);
    for (var dn = -rad; dn <= rad; dn++) {
        let nn = n + dn;
        if (nn < 0 || nn >= i32(P.num_theta)) {
            continue;
        }
        for (var dr = -rad; dr <= rad; dr++) {
            let rr = r + dr;
            if ((dn == 0 && dr == 0) || rr < 0 || rr >= i32(P.num_rho)) {
                continue;
            }
            let j = u32(nn) * P.num_rho + u32(rr);
            let u = acc_in[j];
            if ((j < idx && u >= v) || (j > idx && u > v)) {
                return;
            }
        }
    }
    let k = atomicAdd(&counters[1], 1u);
    if (k < P.capacity) {
        peaks[3u * k] = v;
        peaks[3u * k + 1u] = u32(n);
        peaks[3u * k + 2u] = u32(r);
    }
}

// round(n / d), d != 0, halves up (as div_round in the CPU reference).
fn div_round(n0: i32, d0: i32) -> i32 {
    var n = n0;
    var d = d0;
    if (d < 0) {
        n = -n;
        d = -d;
    }
    let a = 2 * n + d;
    let b = 2 * d;
    if (a >= 0) {
        return a / b;
    }
    return -((-a + b - 1) / b);
}

fn edge_at(x: i32, y: i32) -> bool {
    if (x < 0 || y < 0 || x >= i32(P.width) || y >= i32(P.height)) {
        return false;
    }
    let ux = u32(x);
    return ((edges[u32(y) * P.stride + (ux >> 2u)] >> ((ux & 3u) * 8u)) & 255u) != 0u;
}

fn emit(line: u32, ax: i32, ay: i32, bx: i32, by: i32, votes: u32) {
    let dx = u32(abs(ax - bx));
    let dy = u32(abs(ay - by));
    if (dx * dx + dy * dy < P.min_len_sq) {
        return;
    }
    let k = atomicAdd(&counters[2], 1u);
    if (k < P.capacity) {
        let o = 6u * k;
        peaks[o] = u32(ax);
        peaks[o + 1u] = u32(ay);
        peaks[o + 2u] = u32(bx);
        peaks[o + 3u] = u32(by);
        peaks[o + 4u] = votes;
        peaks[o + 5u] = line;
    }
}

// Walks line i over the edge map and appends its runs of edge pixels as segments
// (x1, y1, x2, y2, votes, line); counters[2] counts them. lines_in holds (theta bin, rho bin)
// pairs from the host, or the peak finder's (votes, theta bin, rho bin) triples, as many as
// counters[1] says (at most n_lines), so that peaks and segments share one submission.
@compute @workgroup_size(64, 1, 1)
fn segments(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    var count = P.n_lines;
    if (P.counted == 1u) {
        count = min(atomicLoad(&counters[1]), P.n_lines);
    }
    if (i >= count) {
        return;
    }
    let at = P.line_stride * i + P.line_stride - 2u;
    let n = lines_in[at];
    let goal = (i32(lines_in[at + 1u]) - P.rho_offset) << TRIG_BITS;
    let c = trig[n];
    let s = trig[P.num_theta + n];
    let steep = abs(c) >= abs(s);
    let len = select(i32(P.width), i32(P.height), steep);
    var in_run = false;
    var ax = 0;
    var ay = 0;
    var bx = 0;
    var by = 0;
    var votes = 0u;
    var gap = 0u;
    for (var t = 0; t < len; t++) {
        var x = t;
        var y = t;
        if (steep) {
            x = div_round(goal - t * s, c);
        } else {
            y = div_round(goal - t * c, s);
        }
        // The first edge pixel across the line at offsets 0, -1, +1, -2, ...
        var hit = false;
        var hx = 0;
        var hy = 0;
        for (var k = 0; k <= 2 * i32(P.corridor); k++) {
            let off = select(k / 2, -(k + 1) / 2, k % 2 == 1);
            let cx = select(x, x + off, steep);
            let cy = select(y + off, y, steep);
            if (edge_at(cx, cy)) {
                hit = true;
                hx = cx;
                hy = cy;
                break;
            }
        }
        if (hit) {
            if (!in_run) {
                in_run = true;
                ax = hx;
                ay = hy;
                votes = 0u;
            }
            bx = hx;
            by = hy;
            votes += 1u;
            gap = 0u;
        } else if (in_run) {
            gap += 1u;
            if (gap > P.max_gap) {
                emit(i, ax, ay, bx, by, votes);
                in_run = false;
                gap = 0u;
            }
        }
    }
    if (in_run) {
        emit(i, ax, ay, bx, by, votes);
    }
}
