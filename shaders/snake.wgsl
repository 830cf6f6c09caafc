// Greedy active contours (Williams and Shah; the IVVI pedestrian extension): the external
// field (one invocation a row) and the evolution (one workgroup a contour, one lane a
// neighbourhood candidate). The GPU side of src/snake.rs, mirrored by
// cpu-reference/src/snake.rs. Integers only: integer square roots in fixed steps, floor
// division; the neighbourhood minima, maxima and the choice are workgroup atomics (order-free).
// No loop but the iterations and the points: llvmpipe bounds an invocation's loop trips
// (65,535), so the iteration cap is 1000 at 64 points.

struct Params {
    width: u32,     // pixels
    height: u32,    // pixels
    count: u32,     // contours
    radius: u32,    // neighbourhood radius, 1 or 2
    max_iter: u32,  // iteration cap
    min_moved: u32, // fewer moves than this end the evolution
    floor: u32,     // least range of an external term
    tv: i32,        // field: vertical-edge threshold on |gv|
    stride16: u32,  // field: words per row of gv (i16, 2 a word)
    w_cont: u32,    // weights, 1/256 units
    w_curv: u32,
    w_fourth: u32,
    w_axis: u32,
    w_dist: u32,
    w_grad: u32,
    _p0: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> gv: array<u32>;
@group(0) @binding(2) var<storage, read> dist_sq: array<u32>;
@group(0) @binding(8) var<storage, read> gh: array<u32>;
@group(0) @binding(3) var<storage, read_write> field_out: array<u32>;
@group(0) @binding(4) var<storage, read> fld: array<u32>;
@group(0) @binding(5) var<storage, read> cmeta: array<i32>;
@group(0) @binding(6) var<storage, read_write> points: array<i32>;
@group(0) @binding(7) var<storage, read_write> status: array<u32>;

#import dispatch

fn root_step(r: u32, b: u32, v: u32) -> u32 {
    let t = r + b;
    return select(r, t, t * t <= v);
}

// Floor square root of v < 2^30 in 15 fixed steps (cpu: snake::isqrt).
fn isqrt(v: u32) -> u32 {
    var r = root_step(0u, 16384u, v);
    r = root_step(r, 8192u, v);
    r = root_step(r, 4096u, v);
    r = root_step(r, 2048u, v);
    r = root_step(r, 1024u, v);
    r = root_step(r, 512u, v);
    r = root_step(r, 256u, v);
    r = root_step(r, 128u, v);
    r = root_step(r, 64u, v);
    r = root_step(r, 32u, v);
    r = root_step(r, 16u, v);
    r = root_step(r, 8u, v);
    r = root_step(r, 4u, v);
    r = root_step(r, 2u, v);
    return root_step(r, 1u, v);
}

fn sq2(a0: i32, b0: i32) -> u32 {
    let a = clamp(a0, -16383, 16383);
    let b = clamp(b0, -16383, 16383);
    return u32(a * a + b * b);
}

fn abs16(w: u32, x: u32) -> u32 {
    let v = i32(((w >> ((x & 1u) * 16u)) & 0xffffu) << 16u) >> 16u;
    return u32(abs(v));
}

// The field, one invocation a row: min((|gv| + |gh|) / 8, 255) | min(isqrt(d²), 255) << 8 | the
// running count of |gv| > tv along the row << 16.
@compute @workgroup_size(64, 1, 1)
fn field(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let y = linear(gid, nwg);
    if (y >= P.height) {
        return;
    }
    var count = 0u;
    let width = runtime_bound(P.width, gid);
    for (var x = 0u; x < width; x++) {
        let a = abs16(gv[y * P.stride16 + (x >> 1u)], x);
        let b = abs16(gh[y * P.stride16 + (x >> 1u)], x);
        if (i32(a) > P.tv) {
            count = min(count + 1u, 65535u);
        }
        let i = y * P.width + x;
        let d = min(isqrt(min(dist_sq[i], 1u << 29u)), 255u);
        field_out[i] = min((a + b) >> 3u, 255u) | (d << 8u) | (count << 16u);
    }
}

var<workgroup> px: array<i32, 64>;
var<workgroup> py: array<i32, 64>;
var<workgroup> lo: array<atomic<u32>, 6>;
var<workgroup> hi: array<atomic<u32>, 6>;
var<workgroup> best: atomic<u32>;
var<workgroup> dsum: atomic<u32>;
var<workgroup> s_moved: u32;
var<workgroup> s_last: u32;
var<workgroup> s_stop: u32;

fn count_at(rowbase: u32, x: i32) -> u32 {
    return fld[rowbase + u32(x)] >> 16u;
}

// Edge pixels at columns a..=b of the row starting at rowbase (0 when b < a).
fn edges_between(rowbase: u32, a0: i32, b0: i32) -> u32 {
    let a = max(a0, 0);
    let b = min(b0, i32(P.width) - 1);
    if (b < a) {
        return 0u;
    }
    var before = 0u;
    if (a > 0) {
        before = count_at(rowbase, a - 1);
    }
    return count_at(rowbase, b) - before;
}

fn at(i: u32, k: i32, n: u32) -> vec2<i32> {
    let j = u32((i32(i) + k + 2 * i32(n)) % i32(n));
    return vec2<i32>(px[j], py[j]);
}

struct Terms {
    cont: u32,
    curv: u32,
    fourth: u32,
    axis: u32,
    dist: u32,
    grad: u32,
}

fn terms(ci: u32, i: u32, n: u32, x: i32, y: i32, dbar16: u32) -> Terms {
    let pm2 = at(i, -2, n);
    let pm1 = at(i, -1, n);
    let pp1 = at(i, 1, n);
    let pp2 = at(i, 2, n);
    var t: Terms;
    let dist16 = isqrt(min(sq2(x - pm1.x, y - pm1.y), 1u << 21u) << 8u);
    let dd = abs(i32(dbar16) - i32(dist16));
    t.cont = u32(dd) * u32(dd);
    t.curv = sq2(pm1.x - 2 * x + pp1.x, pm1.y - 2 * y + pp1.y);
    t.fourth = sq2(
        pm2.x - 4 * pm1.x + 6 * x - 4 * pp1.x + pp2.x,
        pm2.y - 4 * pm1.y + 6 * y - 4 * pp1.y + pp2.y,
    );
    let m = 8u * ci;
    let ax2 = cmeta[m + 2u];
    let top = cmeta[m + 3u];
    let bottom = cmeta[m + 4u];
    let reach = cmeta[m + 5u];
    let rowbase = u32(y) * P.width;
    let ax = ax2 >> 1u;
    var blocked = false;
    if (2 * x < ax2) {
        blocked = edges_between(rowbase, ax - reach, x) > 0u;
    } else {
        blocked = edges_between(rowbase, x, ax + reach) > 0u;
    }
    t.axis = 0u;
    if (!blocked) {
        let over = max(max(top - y, y - bottom), 0);
        t.axis = min(u32(abs(2 * x - ax2)) + 2u * u32(over), 4095u);
    }
    let v = fld[rowbase + u32(x)];
    t.dist = (v >> 8u) & 255u;
    t.grad = 255u - (v & 255u);
    return t;
}

// cpu: snake::scale.
fn scale(e: u32, l: u32, h: u32, fl: u32) -> u32 {
    var r = max(h - l, fl);
    var v = e - l;
    if (r >= (1u << 23u)) {
        let s = firstLeadingBit(r) - 22u;
        r = r >> s;
        v = v >> s;
    }
    return (v * 256u) / max(r, 1u);
}

// One workgroup a contour; lane l < n holds point l for the spacing, lane l < (2r + 1)² one
// candidate of the point being moved. Lane 0 moves it and decides the stop; the others read
// the stop through workgroupUniformLoad, so every barrier is in uniform control flow.
@compute @workgroup_size(64, 1, 1)
fn evolve(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
) {
    let ci = wg.x + wg.y * nwg.x;
    if (ci >= P.count) {
        return;
    }
    let off = u32(cmeta[8u * ci]);
    let n = u32(cmeta[8u * ci + 1u]);
    let w = i32(P.width);
    let h = i32(P.height);
    if (l < n) {
        px[l] = clamp(points[2u * (off + l)], 0, w - 1);
        py[l] = clamp(points[2u * (off + l) + 1u], 0, h - 1);
    }
    if (l < 6u) {
        atomicStore(&lo[l], 0xffffffffu);
        atomicStore(&hi[l], 0u);
    }
    if (l == 0u) {
        atomicStore(&best, 0xffffffffu);
        atomicStore(&dsum, 0u);
        s_moved = 0u;
        s_last = 0u;
        s_stop = 0u;
    }
    workgroupBarrier();
    let r = i32(P.radius);
    let side = 2 * r + 1;
    let kk = u32(side * side);
    let centre = kk / 2u;
    var iters = 0u;
    for (var it = 0u; it < P.max_iter; it++) {
        if (l < n) {
            let b = (l + n - 1u) % n;
            atomicAdd(&dsum, isqrt(min(sq2(px[l] - px[b], py[l] - py[b]), 1u << 21u) << 8u));
        }
        workgroupBarrier();
        let dbar16 = atomicLoad(&dsum) / n;
        for (var i = 0u; i < n; i++) {
            let x = px[i] + i32(l) % side - r;
            let y = py[i] + i32(l) / side - r;
            let valid = l < kk && x >= 0 && y >= 0 && x < w && y < h;
            var t: Terms;
            if (valid) {
                t = terms(ci, i, n, x, y, dbar16);
                atomicMin(&lo[0], t.cont);
                atomicMin(&lo[1], t.curv);
                atomicMin(&lo[2], t.fourth);
                atomicMin(&lo[3], t.axis);
                atomicMin(&lo[4], t.dist);
                atomicMin(&lo[5], t.grad);
                atomicMax(&hi[0], t.cont);
                atomicMax(&hi[1], t.curv);
                atomicMax(&hi[2], t.fourth);
                atomicMax(&hi[3], t.axis);
                atomicMax(&hi[4], t.dist);
                atomicMax(&hi[5], t.grad);
            }
            workgroupBarrier();
            if (valid) {
                var e = P.w_cont * scale(t.cont, 0u, atomicLoad(&hi[0]), 1u);
                e += P.w_curv * scale(t.curv, 0u, atomicLoad(&hi[1]), 1u);
                e += P.w_fourth * scale(t.fourth, 0u, atomicLoad(&hi[2]), 1u);
                e += P.w_axis * scale(t.axis, atomicLoad(&lo[3]), atomicLoad(&hi[3]), P.floor);
                e += P.w_dist * scale(t.dist, atomicLoad(&lo[4]), atomicLoad(&hi[4]), P.floor);
                e += P.w_grad * scale(t.grad, atomicLoad(&lo[5]), atomicLoad(&hi[5]), P.floor);
                var rank = l + 1u;
                if (l == centre) {
                    rank = 0u;
                }
                atomicMin(&best, (e << 5u) | rank);
            }
            workgroupBarrier();
            if (l == 0u) {
                let rank = atomicExchange(&best, 0xffffffffu) & 31u;
                var k = centre;
                if (rank != 0u) {
                    k = rank - 1u;
                }
                let nx = px[i] + i32(k) % side - r;
                let ny = py[i] + i32(k) / side - r;
                if (nx != px[i] || ny != py[i]) {
                    s_moved += 1u;
                    px[i] = nx;
                    py[i] = ny;
                }
            }
            if (l < 6u) {
                atomicStore(&lo[l], 0xffffffffu);
                atomicStore(&hi[l], 0u);
            }
            workgroupBarrier();
        }
        iters += 1u;
        if (l == 0u) {
            s_last = s_moved;
            s_stop = select(0u, 1u, s_moved < P.min_moved);
            s_moved = 0u;
            atomicStore(&dsum, 0u);
        }
        let stop = workgroupUniformLoad(&s_stop);
        if (stop != 0u) {
            break;
        }
    }
    if (l < n) {
        points[2u * (off + l)] = px[l];
        points[2u * (off + l) + 1u] = py[l];
    }
    if (l == 0u) {
        status[2u * ci] = iters;
        status[2u * ci + 1u] = s_last;
    }
}
