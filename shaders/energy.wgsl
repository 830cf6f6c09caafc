// IVVI vehicle-model energies for a whole population: the prefix tables (column and row
// prefix sums, the integral image) built on the GPU, then one invocation per individual, O(1)
// each. The GPU side of src/energy.rs, mirrored by cpu-reference/src/energy.rs (see its module
// docs for the definition). Integers only; the i64 energy is a (lo, hi) pair of u32.

struct Params {
    width: u32,    // image width W, pixels
    height: u32,   // image height H
    stride: u32,   // words per row of a u8 image
    src_w: u32,    // width of the u32 source of col_prefix_u32
    dst: u32,      // word offset of the table written
    count: u32,    // individuals
    // word offsets of the tables read by `energies`
    cgv: u32,
    cdv: u32,
    csv: u32,
    csh: u32,
    rgh: u32,
    rdh: u32,
    ii: u32,
    k0: i32,       // weights, Q16
    k1: i32,
    k2: i32,
    k3: i32,
    k4: i32,
    k5: i32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> img: array<u32>;
@group(0) @binding(2) var<storage, read> src32: array<u32>;
@group(0) @binding(3) var<storage, read_write> tables: array<u32>;
@group(0) @binding(4) var<storage, read> pop: array<i32>;
@group(0) @binding(5) var<storage, read_write> out: array<u32>;
@group(0) @binding(6) var<storage, read> tab: array<u32>;

#import dispatch

fn px(x: u32, y: u32) -> u32 {
    return (img[y * P.stride + (x >> 2u)] >> ((x & 3u) * 8u)) & 255u;
}

// 8-bit edge strength min(255, |s| / 4) of a packed i16 Sobel response (`src32`, `src_w`
// words a row) into a packed u8 image (`tables`, `stride` words a row). One invocation per
// output word (4 pixels).
@compute @workgroup_size(64, 1, 1)
fn strength(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.stride * P.height) {
        return;
    }
    let y = i / P.stride;
    let x0 = (i % P.stride) * 4u;
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = x0 + k;
        if (x < P.width) {
            let bits = (src32[y * P.src_w + (x >> 1u)] >> ((x & 1u) * 16u)) & 0xffffu;
            let v = (i32(bits) << 16u) >> 16u;
            word |= min(u32(abs(v)) / 4u, 255u) << (k * 8u);
        }
    }
    tables[i] = word;
}

// Column prefix sums of a u8 image: (H + 1) x W at `dst`. One invocation a column.
@compute @workgroup_size(64, 1, 1)
fn col_prefix_u8(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let x = linear(gid, nwg);
    if (x >= P.width) {
        return;
    }
    var acc = 0u;
    tables[P.dst + x] = 0u;
    for (var y = 0u; y < P.height; y++) {
        acc += px(x, y);
        tables[P.dst + (y + 1u) * P.width + x] = acc;
    }
}

// Column prefix sums of a u32 source `src_w` wide: (H + 1) x src_w at `dst`.
@compute @workgroup_size(64, 1, 1)
fn col_prefix_u32(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let x = linear(gid, nwg);
    if (x >= P.src_w) {
        return;
    }
    var acc = 0u;
    tables[P.dst + x] = 0u;
    for (var y = 0u; y < P.height; y++) {
        acc += src32[y * P.src_w + x];
        tables[P.dst + (y + 1u) * P.src_w + x] = acc;
    }
}

// Row prefix sums of a u8 image: H x (W + 1) at `dst`. One invocation a row.
@compute @workgroup_size(64, 1, 1)
fn row_prefix(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let y = linear(gid, nwg);
    if (y >= P.height) {
        return;
    }
    let base = P.dst + y * (P.width + 1u);
    var acc = 0u;
    tables[base] = 0u;
    for (var x = 0u; x < P.width; x++) {
        acc += px(x, y);
        tables[base + x + 1u] = acc;
    }
}

// ---- 64-bit helpers on (lo, hi) ----

#import u64

// floor(65536 a / b) for 0 < b < 2^31, saturating (see the CPU reference's `ratio`).
fn ratio(a: u32, b: u32) -> u32 {
    let q = a / b;
    if (q >= 65536u) {
        return 0xffffffffu;
    }
    var rem = a % b;
    var frac = 0u;
    for (var i = 0u; i < 16u; i++) {
        rem = rem << 1u;
        frac = frac << 1u;
        if (rem >= b) {
            rem -= b;
            frac |= 1u;
        }
    }
    return (q << 16u) | frac;
}

fn col_sum(t: u32, stride: u32, c: u32, y0: u32, y1: u32) -> u32 {
    return tab[t + (y1 + 1u) * stride + c] - tab[t + y0 * stride + c];
}

fn row_sum(t: u32, y: u32, x0: u32, x1: u32) -> u32 {
    return tab[t + y * (P.width + 1u) + x1 + 1u] - tab[t + y * (P.width + 1u) + x0];
}

fn half(a: u32, b: u32) -> u32 {
    // (a + b) >> 1 without overflow.
    return (a >> 1u) + (b >> 1u) + (a & b & 1u);
}

fn add_term(acc: ptr<function, array<vec2<u32>, 2>>, k: i32, term: u32) {
    let p = mul32(u32(abs(k)), term);
    if (k >= 0) {
        (*acc)[0] = add64((*acc)[0], p);
    } else {
        (*acc)[1] = add64((*acc)[1], p);
    }
}

// One invocation per individual: 2 words (lo, hi) of the i64 energy, i64::MAX if invalid.
@compute @workgroup_size(64, 1, 1)
fn energies(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.count) {
        return;
    }
    let x = pop[i * 8u];
    let y = pop[i * 8u + 1u];
    let bw = pop[i * 8u + 2u];
    let bh = pop[i * 8u + 3u];
    let t = pop[i * 8u + 4u];
    let m = pop[i * 8u + 5u];
    let r = pop[i * 8u + 6u];
    let valid = x >= 0 && y >= 0 && bw >= 2 && bh >= 2 && x + bw < i32(P.width)
        && y + bh < i32(P.height) && t > 0 && t < m && m < bh && r >= 0 && 2 * r < bw
        && x <= i32(P.width) && bw <= i32(P.width) && y <= i32(P.height) && bh <= i32(P.height)
        && r <= bw;
    if (!valid) {
        out[2u * i] = 0xffffffffu;
        out[2u * i + 1u] = 0x7fffffffu;
        return;
    }
    let ux = u32(x);
    let uy = u32(y);
    let uw = u32(bw);
    let uh = u32(bh);
    let ut = u32(t);
    let um = u32(m);
    let ur = u32(r);
    let sw = 2u * P.width - 1u;
    let axis = 2u * ux + uw;
    let e_sv = ratio(col_sum(P.csv, sw, axis, uy, uy + uh), uh + 1u);
    let e_sh = ratio(col_sum(P.csh, sw, axis, uy, uy + uh), 4u * (uw + 1u));
    let n_v = 255u * 2u * (uh + 1u);
    let n_h = 255u * ((uw - 2u * ur + 1u) + 3u * (uw + 1u));
    let gv_l = col_sum(P.cgv, P.width, ux, uy, uy + uh);
    let gv_r = col_sum(P.cgv, P.width, ux + uw, uy, uy + uh);
    let gv = gv_l + gv_r;
    let dv = col_sum(P.cdv, P.width, ux, uy, uy + uh) + col_sum(P.cdv, P.width, ux + uw, uy, uy + uh);
    let gh = row_sum(P.rgh, uy, ux + ur, ux + uw - ur) + row_sum(P.rgh, uy + ut, ux, ux + uw)
        + row_sum(P.rgh, uy + um, ux, ux + uw) + row_sum(P.rgh, uy + uh, ux, ux + uw);
    let dh = row_sum(P.rdh, uy, ux + ur, ux + uw - ur) + row_sum(P.rdh, uy + ut, ux, ux + uw)
        + row_sum(P.rdh, uy + um, ux, ux + uw) + row_sum(P.rdh, uy + uh, ux, ux + uw);
    let e_gv = ratio(gv, n_v);
    let e_gh = ratio(gh, n_h);
    let e_dv = ratio(dv, n_v);
    let e_dh = ratio(dh, n_h);
    let w1 = P.width + 1u;
    let x1 = ux + uw + 1u;
    let y0 = uy + um;
    let y1 = uy + uh + 1u;
    let s = tab[P.ii + y1 * w1 + x1] - tab[P.ii + y0 * w1 + x1] - tab[P.ii + y1 * w1 + ux]
        + tab[P.ii + y0 * w1 + ux];
    let area = (uw + 1u) * (uh - um + 1u);
    let band = ratio(s, area);
    let e_som = min(65536u - band / 255u, 65536u);
    // The road strip below the box (the CPU reference's E_SC).
    var e_sc = 0u;
    if (uy + uh + 1u < P.height) {
        let d = max(1u, uh / 8u);
        let b0 = uy + uh + 1u;
        let b1 = min(uy + uh + d, P.height - 1u) + 1u;
        let sb = tab[P.ii + b1 * w1 + x1] - tab[P.ii + b0 * w1 + x1] - tab[P.ii + b1 * w1 + ux]
            + tab[P.ii + b0 * w1 + ux];
        let below = ratio(sb, (uw + 1u) * (b1 - b0));
        if (below > band) {
            e_sc = min((below - band) / 255u, 65536u);
        }
    }
    // The weaker side (the CPU reference's E_SIDES).
    let n_side = 255u * (uh + 1u);
    let e_sides = min(ratio(gv_l, n_side), ratio(gv_r, n_side));
    var acc: array<vec2<u32>, 2>;
    acc[0] = vec2<u32>(0u, 0u);
    acc[1] = vec2<u32>(0u, 0u);
    add_term(&acc, P.k0, half(e_sv, e_sh));
    add_term(&acc, P.k1, half(e_gv, e_gh));
    add_term(&acc, P.k2, half(e_dv, e_dh));
    add_term(&acc, P.k3, e_som);
    add_term(&acc, P.k4, e_sc);
    add_term(&acc, P.k5, min(e_sides, 65536u));
    // E = -(positive part - negative part).
    let e = sub64(acc[1], acc[0]);
    out[2u * i] = e.x;
    out[2u * i + 1u] = e.y;
}
