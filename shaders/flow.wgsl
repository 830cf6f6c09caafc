// Pyramidal Lucas-Kanade in integers: the Scharr derivatives of a level, the first frame's
// window of every point (a dispatch a level), and the iterations of every point: a workgroup
// a point (track_group: its 64 invocations share the window's pixels, lane 0 adds their
// exact integer partials), or one invocation a point (track_lanes). Both give the same bits. The GPU side of src/flow.rs, mirrored by cpu-reference/src/flow.rs:
// positions in 1/16384 px, 64-bit sums as (lo, hi) pairs of u32 in two's complement, the
// 2x2 solve by exact integer long division. Results equal the CPU reference bit for bit.

struct Params {
    width: u32,      // this level, pixels
    height: u32,
    stride8: u32,    // words per row of a u8 image at this level
    stride16: u32,   // words per row of an i16 image at this level
    npts: u32,       // points
    win: u32,        // window side, pixels
    level: u32,      // this level (0 = finest)
    top: u32,        // the coarsest level used
    half: i32,       // (win - 1) / 2 px in 1/16384 px
    iters: u32,      // iterations a level
    eps2: u32,       // round(eps * 16384)^2
    min_eig_lo: u32, // the minimum-eigenvalue threshold T (u64)
    min_eig_hi: u32,
    j0: u32,         // the iterations a track_lanes dispatch runs: j0 .. j1
    j1: u32,
    _p0: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> img: array<u32>;
@group(0) @binding(2) var<storage, read> gx: array<u32>;
@group(0) @binding(3) var<storage, read> gy: array<u32>;
// Level-0 positions (x, y), 1/16384 px.
@group(0) @binding(4) var<storage, read> pts: array<i32>;
// Per point and window pixel: (I | Ix << 16, Iy).
@group(0) @binding(5) var<storage, read_write> patches: array<u32>;
// Per point (12 words): (x, y) in 1/16384 px at the last level done, status, error sum;
// track_lanes keeps between its dispatches of one level the window's top-left (x, y), the
// previous step (x, y), and 1 while the point is still iterating.
@group(0) @binding(6) var<storage, read_write> state: array<u32>;
@group(0) @binding(7) var<storage, read_write> out_dx: array<u32>;
@group(0) @binding(8) var<storage, read_write> out_dy: array<u32>;

const FRAC: u32 = 14u;
const ONE: i32 = 16384;
const MAX_STEP: i32 = 536870912; // 2^29: 2^15 px
const OSCILLATION: i32 = 164;

#import dispatch
#import u64

// Reflect-101 without a loop (llvmpipe caps the loop iterations of an invocation, see
// `track`): two reflections suffice for every index used here, within [-win, n + win] with
// n >= win (the pyramid keeps every level larger than the window).
fn reflect101(i: i32, n: i32) -> i32 {
    var j = i;
    if (j < 0) {
        j = -j;
    }
    if (j >= n) {
        j = 2 * (n - 1) - j;
    }
    if (j < 0) {
        j = -j;
    }
    return clamp(j, 0, n - 1);
}

fn u8_at(x: i32, y: i32) -> i32 {
    let xx = u32(reflect101(x, i32(P.width)));
    let yy = u32(reflect101(y, i32(P.height)));
    return i32((img[yy * P.stride8 + (xx >> 2u)] >> ((xx & 3u) * 8u)) & 255u);
}

fn lane16(w: u32, x: u32) -> i32 {
    return i32(((w >> ((x & 1u) * 16u)) & 0xffffu) << 16u) >> 16u;
}

// Derivatives are zero outside the level (OpenCV's constant border of derivI).
fn dx_at(x: i32, y: i32) -> i32 {
    if (x < 0 || y < 0 || x >= i32(P.width) || y >= i32(P.height)) {
        return 0;
    }
    return lane16(gx[u32(y) * P.stride16 + (u32(x) >> 1u)], u32(x));
}

fn dy_at(x: i32, y: i32) -> i32 {
    if (x < 0 || y < 0 || x >= i32(P.width) || y >= i32(P.height)) {
        return 0;
    }
    return lane16(gy[u32(y) * P.stride16 + (u32(x) >> 1u)], u32(x));
}

// ---- signed 64-bit helpers (two's complement (lo, hi)) ----

fn i64_of(v: i32) -> vec2<u32> {
    return vec2<u32>(u32(v), select(0u, 0xffffffffu, v < 0));
}

fn is_neg(a: vec2<u32>) -> bool {
    return (a.y >> 31u) == 1u;
}

fn neg64(a: vec2<u32>) -> vec2<u32> {
    return sub64(vec2<u32>(0u, 0u), a);
}

fn abs64(a: vec2<u32>) -> vec2<u32> {
    return select(a, neg64(a), is_neg(a));
}

// The product of two i32 as i64.
fn muls(a: i32, b: i32) -> vec2<u32> {
    let m = mul32(uabs(a), uabs(b));
    return select(m, neg64(m), (a < 0) != (b < 0) && (m.x != 0u || m.y != 0u));
}

// Arithmetic shift right (floor) of a signed value, s < 64.
fn sar64(a: vec2<u32>, s: u32) -> vec2<u32> {
    if (s == 0u) {
        return a;
    }
    let hi = bitcast<i32>(a.y);
    if (s >= 32u) {
        return vec2<u32>(bitcast<u32>(hi >> (s - 32u)), bitcast<u32>(hi >> 31u));
    }
    return vec2<u32>((a.x >> s) | (a.y << (32u - s)), bitcast<u32>(hi >> s));
}

fn shl16(a: vec2<u32>) -> vec2<u32> {
    return vec2<u32>(a.x << 16u, (a.y << 16u) | (a.x >> 16u));
}

fn bitlen64(a: vec2<u32>) -> u32 {
    if (a.y != 0u) {
        return 64u - countLeadingZeros(a.y);
    }
    return 32u - countLeadingZeros(a.x);
}

fn max64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    return select(a, b, lt64(a, b));
}

// round(n / d) in 1/16384 units, d > 0 (see cpu-reference/src/flow.rs `div_q14`).
fn div_q14(n: vec2<u32>, d: vec2<u32>) -> i32 {
    let m = abs64(n);
    let t = max(bitlen64(max64(m, d)), 31u) - 31u;
    let mm = shr64(m, t).x;
    let dd = shr64(d, t).x;
    var mag = MAX_STEP;
    if (dd != 0u && mm / dd < 32768u) {
        var q = mm / dd;
        var r = mm % dd;
        for (var k = 0u; k < 15u; k = k + 1u) {
            r = r << 1u;
            q = q << 1u;
            if (r >= dd) {
                r = r - dd;
                q = q | 1u;
            }
        }
        mag = i32((q + 1u) >> 1u);
    }
    return select(mag, -mag, is_neg(n));
}

fn outside(ix: i32, iy: i32) -> bool {
    let win = i32(P.win);
    return ix < -win || ix >= i32(P.width) || iy < -win || iy >= i32(P.height);
}

fn weights(fx: i32, fy: i32) -> vec4<i32> {
    let s = ONE;
    let h = ONE / 2;
    let w00 = ((s - fx) * (s - fy) + h) >> FRAC;
    let w01 = (fx * (s - fy) + h) >> FRAC;
    let w10 = ((s - fx) * fy + h) >> FRAC;
    return vec4<i32>(w00, w01, w10, s - w00 - w01 - w10);
}

fn sample_u8(x: i32, y: i32, w: vec4<i32>) -> i32 {
    let v = w.x * u8_at(x, y) + w.y * u8_at(x + 1, y) + w.z * u8_at(x, y + 1) + w.w * u8_at(x + 1, y + 1);
    return (v + 256) >> 9u;
}

// ---- kernels ----

// One invocation a word of the i16 outputs (two pixels): OpenCV's LK Scharr derivatives.
@compute @workgroup_size(64, 1, 1)
fn scharr(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.stride16 * P.height) {
        return;
    }
    let y = i32(p / P.stride16);
    let x0 = (p % P.stride16) * 2u;
    var wdx = 0u;
    var wdy = 0u;
    for (var k = 0u; k < 2u; k = k + 1u) {
        let x = i32(x0 + k);
        if (x >= i32(P.width)) {
            break;
        }
        // Vertical pass at x - 1 and x + 1 (and x for dy), reflect-101 (u8_at reflects).
        let xl = reflect101(x - 1, i32(P.width));
        let xr = reflect101(x + 1, i32(P.width));
        let t0l = (u8_at(xl, y - 1) + u8_at(xl, y + 1)) * 3 + u8_at(xl, y) * 10;
        let t0r = (u8_at(xr, y - 1) + u8_at(xr, y + 1)) * 3 + u8_at(xr, y) * 10;
        let t1l = u8_at(xl, y + 1) - u8_at(xl, y - 1);
        let t1r = u8_at(xr, y + 1) - u8_at(xr, y - 1);
        let t1c = u8_at(x, y + 1) - u8_at(x, y - 1);
        let vdx = t0r - t0l;
        let vdy = (t1r + t1l) * 3 + t1c * 10;
        wdx = wdx | ((u32(vdx) & 0xffffu) << (16u * k));
        wdy = wdy | ((u32(vdy) & 0xffffu) << (16u * k));
    }
    out_dx[p] = wdx;
    out_dy[p] = wdy;
}

// The top-left of a point's window at this level, 1/16384 px.
fn prev_tl(i: u32) -> vec2<i32> {
    return vec2<i32>((pts[2u * i] >> P.level) - P.half, (pts[2u * i + 1u] >> P.level) - P.half);
}

// One invocation a (point, window pixel): the first frame's sample and derivatives.
@compute @workgroup_size(64, 1, 1)
fn patch_values(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    let area = P.win * P.win;
    if (p >= P.npts * area) {
        return;
    }
    let i = p / area;
    let k = p % area;
    let tl = prev_tl(i);
    let ix = tl.x >> FRAC;
    let iy = tl.y >> FRAC;
    if (outside(ix, iy)) {
        return;
    }
    let w = weights(tl.x & (ONE - 1), tl.y & (ONE - 1));
    let sx = ix + i32(k % P.win);
    let sy = iy + i32(k / P.win);
    let iv = sample_u8(sx, sy, w);
    let vx = w.x * dx_at(sx, sy) + w.y * dx_at(sx + 1, sy) + w.z * dx_at(sx, sy + 1) + w.w * dx_at(sx + 1, sy + 1);
    let vy = w.x * dy_at(sx, sy) + w.y * dy_at(sx + 1, sy) + w.z * dy_at(sx, sy + 1) + w.w * dy_at(sx + 1, sy + 1);
    let ddx = (vx + 8192) >> FRAC;
    let ddy = (vy + 8192) >> FRAC;
    patches[2u * p] = (u32(iv) & 0xffffu) | (u32(ddx) << 16u);
    patches[2u * p + 1u] = u32(ddy);
}

fn patch_i(w0: u32) -> i32 {
    return i32(w0 & 0xffffu);
}

fn patch_dx(w0: u32) -> i32 {
    return bitcast<i32>(w0) >> 16u;
}

// One step A^-1 b in 1/16384 px, (dx, dy, 1), or (0, 0, 0) when the system shifted below
// 2^30 is singular (see cpu-reference/src/flow.rs `solve_step`).
fn solve(a11: vec2<u32>, a12: vec2<u32>, a22: vec2<u32>, b1: vec2<u32>, b2: vec2<u32>) -> vec3<i32> {
    let big = max64(max64(max64(a11, a22), abs64(a12)), max64(abs64(b1), abs64(b2)));
    let s = max(bitlen64(big), 30u) - 30u;
    let c11 = bitcast<i32>(sar64(a11, s).x);
    let c12 = bitcast<i32>(sar64(a12, s).x);
    let c22 = bitcast<i32>(sar64(a22, s).x);
    let c1 = bitcast<i32>(sar64(b1, s).x);
    let c2 = bitcast<i32>(sar64(b2, s).x);
    let det = sub64(muls(c11, c22), muls(c12, c12));
    if (is_neg(det) || (det.x == 0u && det.y == 0u)) {
        return vec3<i32>(0, 0, 0);
    }
    return vec3<i32>(
        div_q14(sub64(muls(c12, c2), muls(c22, c1)), det),
        div_q14(sub64(muls(c12, c1), muls(c11, c2)), det),
        1,
    );
}

// Whether lambda_min(A) >= T, on A shifted below 2^30.
fn textured(a11: vec2<u32>, a12: vec2<u32>, a22: vec2<u32>) -> bool {
    let s = max(bitlen64(max64(max64(a11, a22), abs64(a12))), 30u) - 30u;
    let b11 = sar64(a11, s).x;
    let b22 = sar64(a22, s).x;
    let b12 = bitcast<i32>(sar64(a12, s).x);
    let tt = shr64(vec2<u32>(P.min_eig_lo, P.min_eig_hi), s);
    if (tt.y != 0u || b11 < tt.x || b22 < tt.x) {
        return false;
    }
    return !lt64(mul32(b11 - tt.x, b22 - tt.x), mul32(uabs(b12), uabs(b12)));
}

// ---- the tracker: a workgroup a point ----

const LANES: u32 = 64u;

// Exact workgroup sums of i32 partials: every lane writes its partial of a slot, and lane 0
// adds the 64 of them into an i64 (`total`) after a barrier. Slots: 0-2 A11 A12 A22, 3-4 b1
// b2, 5 the error.
var<workgroup> part: array<array<i32, 64>, 6>;
var<workgroup> s_n: vec2<i32>;
var<workgroup> s_run: u32;

fn total(k: u32) -> vec2<u32> {
    var t = vec2<u32>(0u, 0u);
    for (var m = 0u; m < LANES; m = m + 1u) {
        t = add64(t, i64_of(part[k][m]));
    }
    return t;
}

// The large-window kernel, one workgroup a point (for hardware GPUs): this level's iterations (img = the second frame at this level).
// Lane 0 decides (the solve, the stops, the state); the others read its decisions through
// workgroupUniformLoad, so every barrier is in uniform control flow.
@compute @workgroup_size(64, 1, 1)
fn track_group(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
) {
    let i = wg.x + wg.y * nwg.x;
    if (i >= P.npts) {
        return;
    }
    let st = 12u * i;
    let area = P.win * P.win;
    let base = i * area;
    let tl = prev_tl(i);
    // The window sums of this lane's pixels (pixel k = l, l + 64, ...).
    var r11 = 0i;
    var r12 = 0i;
    var r22 = 0i;
    for (var k = l; k < area; k = k + LANES) {
        let ux = patch_dx(patches[2u * (base + k)]);
        let uy = bitcast<i32>(patches[2u * (base + k) + 1u]);
        r11 = r11 + ux * ux;
        r12 = r12 + ux * uy;
        r22 = r22 + uy * uy;
    }
    part[0][l] = r11;
    part[1][l] = r12;
    part[2][l] = r22;
    workgroupBarrier();
    // Lane 0's bookkeeping (meaningful in lane 0 only).
    var status = 0u;
    var center = vec2<i32>(0, 0);
    var live = false;
    var prev_d = vec2<i32>(0, 0);
    var a11 = vec2<u32>(0u, 0u);
    var a12 = vec2<u32>(0u, 0u);
    var a22 = vec2<u32>(0u, 0u);
    if (l == 0u) {
        status = state[st + 2u];
        if (P.level == P.top) {
            center = vec2<i32>(pts[2u * i] >> P.level, pts[2u * i + 1u] >> P.level);
        } else {
            center = vec2<i32>(bitcast<i32>(state[st]) << 1u, bitcast<i32>(state[st + 1u]) << 1u);
        }
        a11 = total(0u);
        a12 = total(1u);
        a22 = total(2u);
        live = !outside(tl.x >> FRAC, tl.y >> FRAC) && textured(a11, a12, a22);
        if (!live && P.level == 0u) {
            status = 0u;
        }
        s_n = center - vec2<i32>(P.half, P.half);
        s_run = select(0u, 1u, live);
    }
    var n = workgroupUniformLoad(&s_n);
    var running = workgroupUniformLoad(&s_run);
    for (var j = 0u; j < P.iters; j = j + 1u) {
        if (running == 0u) {
            break;
        }
        let nx = n.x >> FRAC;
        let ny = n.y >> FRAC;
        if (outside(nx, ny)) {
            if (l == 0u && P.level == 0u) {
                status = 0u;
            }
            break;
        }
        let w = weights(n.x & (ONE - 1), n.y & (ONE - 1));
        var r1 = 0i;
        var r2 = 0i;
        for (var k = l; k < area; k = k + LANES) {
            let w0 = patches[2u * (base + k)];
            let d = sample_u8(nx + i32(k % P.win), ny + i32(k / P.win), w) - patch_i(w0);
            r1 = r1 + d * patch_dx(w0);
            r2 = r2 + d * bitcast<i32>(patches[2u * (base + k) + 1u]);
        }
        part[3][l] = r1;
        part[4][l] = r2;
        workgroupBarrier();
        if (l == 0u) {
            let b1 = total(3u);
            let b2 = total(4u);
            let sol = solve(a11, a12, a22, b1, b2);
            var run = 1u;
            var m = n;
            if (sol.z == 0) {
                run = 0u;
            } else {
                let d = sol.xy;
                m = m + d;
                if (abs(d.x) <= ONE && abs(d.y) <= ONE && u32(d.x * d.x) + u32(d.y * d.y) <= P.eps2) {
                    run = 0u;
                } else if (j > 0u && abs(d.x + prev_d.x) < OSCILLATION && abs(d.y + prev_d.y) < OSCILLATION) {
                    m = m - vec2<i32>(d.x >> 1u, d.y >> 1u);
                    run = 0u;
                }
                prev_d = d;
            }
            s_n = m;
            s_run = run;
        }
        n = workgroupUniformLoad(&s_n);
        running = workgroupUniformLoad(&s_run);
    }
    // Level 0: the error of the final windows (every lane its pixels).
    if (l == 0u) {
        if (live) {
            center = n + vec2<i32>(P.half, P.half);
        }
        // At level 0 a tracked point was live; its final window must lie inside.
        if (P.level == 0u && status == 1u && outside(n.x >> FRAC, n.y >> FRAC)) {
            status = 0u;
        }
        let go = select(0u, status, P.level == 0u);
        s_n = center - vec2<i32>(P.half, P.half);
        s_run = go;
    }
    let m = workgroupUniformLoad(&s_n);
    var e = 0i;
    if (workgroupUniformLoad(&s_run) == 1u) {
        let w = weights(m.x & (ONE - 1), m.y & (ONE - 1));
        let ix = m.x >> FRAC;
        let iy = m.y >> FRAC;
        for (var k = l; k < area; k = k + LANES) {
            let j = sample_u8(ix + i32(k % P.win), iy + i32(k / P.win), w);
            e = e + abs(j - patch_i(patches[2u * (base + k)]));
        }
    }
    part[5][l] = e;
    workgroupBarrier();
    if (l == 0u) {
        state[st] = bitcast<u32>(center.x);
        state[st + 1u] = bitcast<u32>(center.y);
        state[st + 2u] = status;
        state[st + 3u] = total(5u).x;
    }
}

// Sum over the window of |J - I| (level 0's error) at top-left n.
fn error_sum(base: u32, n: vec2<i32>) -> u32 {
    let w = weights(n.x & (ONE - 1), n.y & (ONE - 1));
    let ix = n.x >> FRAC;
    let iy = n.y >> FRAC;
    var e = 0u;
    for (var yy = 0u; yy < P.win; yy = yy + 1u) {
        for (var xx = 0u; xx < P.win; xx = xx + 1u) {
            let k = base + yy * P.win + xx;
            let j = sample_u8(ix + i32(xx), iy + i32(yy), w);
            e = e + uabs(j - patch_i(patches[2u * k]));
        }
    }
    return e;
}

// The small-window kernel, one invocation a point (fastest on CPU adapters: llvmpipe runs
// barriers as coroutine switches): iterations j0 .. j1 of this level (img = the second frame at this
// level). llvmpipe stops the loops nested in one outer loop of an invocation after 65535
// iterations in all, so the host splits a level's iterations over dispatches of at most
// 32768 / (win^2 + win) iterations each; the state carries them over.
@compute @workgroup_size(64, 1, 1)
fn track_lanes(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.npts) {
        return;
    }
    let st = 12u * i;
    var status = state[st + 2u];
    var center = vec2<i32>(bitcast<i32>(state[st]), bitcast<i32>(state[st + 1u]));
    var n = vec2<i32>(bitcast<i32>(state[st + 4u]), bitcast<i32>(state[st + 5u]));
    var prev_d = vec2<i32>(bitcast<i32>(state[st + 6u]), bitcast<i32>(state[st + 7u]));
    var running = state[st + 8u];
    let base = i * P.win * P.win;
    let tl = prev_tl(i);
    let skip = outside(tl.x >> FRAC, tl.y >> FRAC);
    var a11 = vec2<u32>(0u, 0u);
    var a12 = vec2<u32>(0u, 0u);
    var a22 = vec2<u32>(0u, 0u);
    if (!skip && (P.j0 == 0u || running == 1u)) {
        for (var yy = 0u; yy < P.win; yy = yy + 1u) {
            var r11 = 0i;
            var r12 = 0i;
            var r22 = 0i;
            for (var xx = 0u; xx < P.win; xx = xx + 1u) {
                let k = base + yy * P.win + xx;
                let ux = patch_dx(patches[2u * k]);
                let uy = bitcast<i32>(patches[2u * k + 1u]);
                r11 = r11 + ux * ux;
                r12 = r12 + ux * uy;
                r22 = r22 + uy * uy;
            }
            a11 = add64(a11, i64_of(r11));
            a12 = add64(a12, i64_of(r12));
            a22 = add64(a22, i64_of(r22));
        }
    }
    if (P.j0 == 0u) {
        if (P.level == P.top) {
            center = vec2<i32>(pts[2u * i] >> P.level, pts[2u * i + 1u] >> P.level);
        } else {
            center = vec2<i32>(center.x << 1u, center.y << 1u);
        }
        running = 0u;
        if (!skip && textured(a11, a12, a22)) {
            running = 1u;
            n = center - vec2<i32>(P.half, P.half);
            prev_d = vec2<i32>(0, 0);
        } else if (P.level == 0u) {
            status = 0u;
        }
    }
    if (running == 1u) {
        for (var j = P.j0; j < P.j1; j = j + 1u) {
            let nx = n.x >> FRAC;
            let ny = n.y >> FRAC;
            if (outside(nx, ny)) {
                if (P.level == 0u) {
                    status = 0u;
                }
                running = 0u;
                break;
            }
            let w = weights(n.x & (ONE - 1), n.y & (ONE - 1));
            var b1 = vec2<u32>(0u, 0u);
            var b2 = vec2<u32>(0u, 0u);
            for (var yy = 0u; yy < P.win; yy = yy + 1u) {
                var r1 = 0i;
                var r2 = 0i;
                for (var xx = 0u; xx < P.win; xx = xx + 1u) {
                    let k = base + yy * P.win + xx;
                    let w0 = patches[2u * k];
                    let d = sample_u8(nx + i32(xx), ny + i32(yy), w) - patch_i(w0);
                    r1 = r1 + d * patch_dx(w0);
                    r2 = r2 + d * bitcast<i32>(patches[2u * k + 1u]);
                }
                b1 = add64(b1, i64_of(r1));
                b2 = add64(b2, i64_of(r2));
            }
            let sol = solve(a11, a12, a22, b1, b2);
            if (sol.z == 0) {
                running = 0u;
                break;
            }
            let d = sol.xy;
            n = n + d;
            if (abs(d.x) <= ONE && abs(d.y) <= ONE && u32(d.x * d.x) + u32(d.y * d.y) <= P.eps2) {
                running = 0u;
                break;
            }
            if (j > 0u && abs(d.x + prev_d.x) < OSCILLATION && abs(d.y + prev_d.y) < OSCILLATION) {
                n = n - vec2<i32>(d.x >> 1u, d.y >> 1u);
                running = 0u;
                break;
            }
            prev_d = d;
        }
        if (running == 0u || P.j1 == P.iters) {
            running = 0u;
            center = n + vec2<i32>(P.half, P.half);
        }
    }
    var err = 0u;
    if (P.level == 0u && P.j1 == P.iters && status == 1u) {
        let m = center - vec2<i32>(P.half, P.half);
        if (outside(m.x >> FRAC, m.y >> FRAC)) {
            status = 0u;
        } else {
            err = error_sum(base, m);
        }
    }
    state[st] = bitcast<u32>(center.x);
    state[st + 1u] = bitcast<u32>(center.y);
    state[st + 2u] = status;
    state[st + 3u] = err;
    state[st + 4u] = bitcast<u32>(n.x);
    state[st + 5u] = bitcast<u32>(n.y);
    state[st + 6u] = bitcast<u32>(prev_d.x);
    state[st + 7u] = bitcast<u32>(prev_d.y);
    state[st + 8u] = running;
}
