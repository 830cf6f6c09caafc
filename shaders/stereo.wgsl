// Block stereo matching (SAD) equal to OpenCV's StereoBM. The GPU side of src/stereo.rs,
// mirrored by cpu-reference/src/stereo.rs (see its module docs for the definition).
// Integers only; every sum is exact (u32 prefix sums wrap, their differences do not).
//
// Passes: prefilter (xsobel, or norm_vsum + norm) on each image; per band of rows
// cost_columns (the block-row sums of |L - R| per extended column and disparity index, and of
// the texture term as plane `nd`, slid down the rows) then prefix_rows (prefix sums along the
// columns, in place) then winner (per pixel: block sums as two reads a disparity, first
// minimum, texture and uniqueness tests, sub-pixel); lr_fill + finish (left-right check and
// the valid rectangle); cc_init, cc_merge, cc_count, cc_apply (speckle filter: union-find with
// atomicMin, the roots are the smallest index of each region, so the regions and their sizes
// do not depend on the order of the merges); pack (i32 -> packed i16). band_mask is IVVI's
// distance filter.

struct Params {
    width: u32,        // pixels
    height: u32,       // pixels
    stride: u32,       // words per row of a u8 image
    cap: i32,          // prefilter cap
    r: i32,            // block_size / 2
    nd: i32,           // num_disparities
    mindisp: i32,      // min_disparity
    lofs: i32,         // first matched column
    rofs: i32,         // right-image offset
    cols: i32,         // matched columns from lofs
    ncols: i32,        // extended cost columns (cols + 2 r)
    b0: i32,           // first row of this band
    b1: i32,           // one past the last row of this band
    texture: i32,      // texture threshold
    uniq: i32,         // uniqueness ratio, %
    invalid: i32,      // (mindisp - 1) * 16
    x0: i32,           // valid rectangle: columns x0..x1, rows y0..y1
    x1: i32,
    y0: i32,
    y1: i32,
    lr: i32,           // disp12_max_diff * 16, or -1
    min_x1: i32,       // left-right check columns min_x1..max_x1
    max_x1: i32,
    speckle_size: i32, // largest region removed, pixels
    speckle_range: i32,// largest step inside a region, 1/16 px
    pf_r: i32,         // normalized prefilter window / 2
    scale_g: i32,      // normalized prefilter fixed-point scales
    scale_s: i32,
    out_stride: u32,   // words per row of an i16 image
    band_lo: i32,      // band_mask window, 1/16 px
    band_hi: i32,
    mask_stride: u32,  // words per row of the u8 mask
    plane_a: i32,      // above_plane: threshold a x + b y + c, 1/4096 px
    plane_b: i32,
    plane_c: i32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> pre: array<u32>;
@group(0) @binding(3) var<storage, read_write> vsum: array<i32>;
@group(0) @binding(4) var<storage, read> lp: array<u32>;
@group(0) @binding(5) var<storage, read> rp: array<u32>;
@group(0) @binding(6) var<storage, read_write> vol: array<u32>;
@group(0) @binding(7) var<storage, read_write> disp: array<i32>;
@group(0) @binding(8) var<storage, read_write> cost: array<i32>;
@group(0) @binding(9) var<storage, read_write> d2: array<i32>;
@group(0) @binding(10) var<storage, read_write> labels: array<atomic<u32>>;
@group(0) @binding(11) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(12) var<storage, read_write> out16: array<u32>;
@group(0) @binding(13) var<storage, read> disp16: array<u32>;
@group(0) @binding(14) var<storage, read_write> mask: array<u32>;

const NONE: u32 = 0xffffffffu;

#import dispatch
#import union_find

fn src_px(x: i32, y: i32) -> i32 {
    let i = u32(y) * P.stride + (u32(x) >> 2u);
    return i32((src[i] >> ((u32(x) & 3u) * 8u)) & 255u);
}

fn capped(v: i32) -> u32 {
    return u32(clamp(v, -P.cap, P.cap) + P.cap);
}

// ---- prefilters: one invocation per output word (4 pixels) ----

fn xsobel_px(x: i32, y: i32) -> u32 {
    let w = i32(P.width);
    let h = i32(P.height);
    if (x == 0 || x == w - 1 || (h % 2 == 1 && y == h - 1)) {
        return u32(P.cap);
    }
    var ya = y - 1;
    if (ya < 0) {
        ya = 1;
    }
    var yc = y + 1;
    if (yc >= h) {
        yc = h - 2;
    }
    let da = src_px(x + 1, ya) - src_px(x - 1, ya);
    let db = src_px(x + 1, y) - src_px(x - 1, y);
    let dc = src_px(x + 1, yc) - src_px(x - 1, yc);
    return capped(da + 2 * db + dc);
}

@compute @workgroup_size(64, 1, 1)
fn xsobel(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.stride * P.height) {
        return;
    }
    let y = i32(i / P.stride);
    let x0 = i32(i % P.stride) * 4;
    var word = 0u;
    for (var k = 0; k < 4; k++) {
        if (x0 + k < i32(P.width)) {
            word |= xsobel_px(x0 + k, y) << (u32(k) * 8u);
        }
    }
    pre[i] = word;
}

// Column sums over rows y - pf_r ..= y + pf_r (replicated), one invocation a column.
@compute @workgroup_size(64, 1, 1)
fn norm_vsum(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let x = i32(linear(gid, nwg));
    let w = i32(P.width);
    let h = i32(P.height);
    if (x >= w) {
        return;
    }
    var s = 0;
    for (var j = -P.pf_r; j <= P.pf_r; j++) {
        s += src_px(x, clamp(j, 0, h - 1));
    }
    vsum[x] = s;
    for (var y = 1; y < h; y++) {
        s += src_px(x, min(y + P.pf_r, h - 1)) - src_px(x, max(y - P.pf_r - 1, 0));
        vsum[y * w + x] = s;
    }
}

fn norm_px(x: i32, y: i32) -> u32 {
    let w = i32(P.width);
    let h = i32(P.height);
    var s = 0;
    for (var i = -P.pf_r; i <= P.pf_r; i++) {
        s += vsum[y * w + clamp(x + i, 0, w - 1)];
    }
    let c = 4 * src_px(x, y) + src_px(max(x - 1, 0), y) + src_px(min(x + 1, w - 1), y)
        + src_px(x, max(y - 1, 0)) + src_px(x, min(y + 1, h - 1));
    return capped((c * P.scale_g - s * P.scale_s) >> 10u);
}

@compute @workgroup_size(64, 1, 1)
fn norm(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.stride * P.height) {
        return;
    }
    let y = i32(i / P.stride);
    let x0 = i32(i % P.stride) * 4;
    var word = 0u;
    for (var k = 0; k < 4; k++) {
        if (x0 + k < i32(P.width)) {
            word |= norm_px(x0 + k, y) << (u32(k) * 8u);
        }
    }
    pre[i] = word;
}

// ---- matching ----

fn lpx(x: i32, y: i32) -> i32 {
    let i = u32(y) * P.stride + (u32(x) >> 2u);
    return i32((lp[i] >> ((u32(x) & 3u) * 8u)) & 255u);
}

fn rpx(x: i32, y: i32) -> i32 {
    let i = u32(y) * P.stride + (u32(x) >> 2u);
    return i32((rp[i] >> ((u32(x) & 3u) * 8u)) & 255u);
}

// The cost of block column (lc, rc) on `row` for plane p (plane nd: the texture term).
fn term(row: i32, lc: i32, rc: i32, p: i32) -> i32 {
    let l = lpx(lc, row);
    if (p == P.nd) {
        return abs(l - P.cap);
    }
    return abs(l - rpx(rc, row));
}

// One invocation per (extended column c, plane p); slides down the band's rows.
// vol[(y - b0) * (ncols + 1) * planes + (c + 1) * planes + p]; column 0 stays 0.
@compute @workgroup_size(64, 1, 1)
fn cost_columns(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    let planes = u32(P.nd + 1);
    if (i >= u32(P.ncols) * planes) {
        return;
    }
    let p = i32(i % planes);
    let c = i32(i / planes);
    let w = i32(P.width);
    let k = c - P.r;
    let lc = clamp(k, -P.lofs, w - 1 - P.lofs) + P.lofs;
    let rc = clamp(k, -P.rofs, w - P.nd - P.rofs) + P.rofs + p;
    var s = 0;
    for (var j = P.b0 - P.r; j <= P.b0 + P.r; j++) {
        s += term(j, lc, rc, p);
    }
    let row_words = u32(P.ncols + 1) * planes;
    let at = u32(c + 1) * planes + u32(p);
    vol[at] = u32(s);
    for (var y = P.b0 + 1; y < P.b1; y++) {
        s += term(y + P.r, lc, rc, p) - term(y - P.r - 1, lc, rc, p);
        vol[u32(y - P.b0) * row_words + at] = u32(s);
    }
}

// One invocation per (band row, plane): prefix sums along the columns, in place.
@compute @workgroup_size(64, 1, 1)
fn prefix_rows(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    let planes = u32(P.nd + 1);
    if (i >= u32(P.b1 - P.b0) * planes) {
        return;
    }
    let p = i % planes;
    let base = (i / planes) * u32(P.ncols + 1) * planes;
    vol[base + p] = 0u;
    var acc = 0u;
    for (var c = 1u; c <= u32(P.ncols); c++) {
        let at = base + c * planes + p;
        acc += vol[at];
        vol[at] = acc;
    }
}

fn block_sum(base: u32, lx: u32, p: u32) -> i32 {
    let planes = u32(P.nd + 1);
    let wsz = u32(2 * P.r + 1);
    return i32(vol[base + (lx + wsz) * planes + p] - vol[base + lx * planes + p]);
}

// One invocation per pixel of the band's rows.
@compute @workgroup_size(64, 1, 1)
fn winner(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * u32(P.b1 - P.b0)) {
        return;
    }
    let x = i32(i % P.width);
    let y = P.b0 + i32(i / P.width);
    let o = u32(y) * P.width + u32(x);
    if (x < P.lofs || x >= P.lofs + P.cols) {
        disp[o] = P.invalid;
        cost[o] = 0;
        return;
    }
    let lx = u32(x - P.lofs);
    let base = u32(y - P.b0) * u32(P.ncols + 1) * u32(P.nd + 1);
    disp[o] = P.invalid;
    cost[o] = 0;
    if (block_sum(base, lx, u32(P.nd)) < P.texture) {
        return;
    }
    var best = 0x7fffffff;
    var mind = 0;
    for (var d = 0; d < P.nd; d++) {
        let s = block_sum(base, lx, u32(d));
        if (s < best) {
            best = s;
            mind = d;
        }
    }
    if (P.uniq > 0) {
        let thresh = best + best * P.uniq / 100;
        for (var d = 0; d < P.nd; d++) {
            if ((d < mind - 1 || d > mind + 1) && block_sum(base, lx, u32(d)) <= thresh) {
                return;
            }
        }
    }
    var p = 0;
    var n = 0;
    if (mind > 0 && mind < P.nd - 1) {
        p = block_sum(base, lx, u32(mind + 1));
        n = block_sum(base, lx, u32(mind - 1));
    }
    let den = p + n - 2 * best + abs(p - n);
    var frac = 0;
    if (den != 0) {
        frac = (p - n) * 256 / den;
    }
    disp[o] = ((P.nd - mind - 1 + P.mindisp) * 256 + frac + 15) >> 4u;
    cost[o] = best;
}

// Left-right check, step 1: for right-image pixel x2 of a valid row, the disparity of the
// left pixel of least cost (the leftmost on ties) that lands on it. One invocation a pixel.
@compute @workgroup_size(64, 1, 1)
fn lr_fill(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * u32(P.y1 - P.y0)) {
        return;
    }
    let x2 = i32(i % P.width);
    let y = P.y0 + i32(i / P.width);
    let row = y * i32(P.width);
    let lo = max(x2 + P.mindisp, P.min_x1);
    let hi = min(x2 + P.mindisp + P.nd, P.max_x1 - 1);
    var bestc = 0x7fffffff;
    var bd = P.invalid;
    for (var x = lo; x <= hi; x++) {
        let d = disp[row + x];
        if (d == P.invalid || x - ((d + 8) >> 4u) != x2) {
            continue;
        }
        let c = cost[row + x];
        if (c < bestc) {
            bestc = c;
            bd = d;
        }
    }
    d2[row + x2] = bd;
}

fn lr_bad(row: i32, xx: i32, d: i32) -> bool {
    if (xx < 0 || xx >= i32(P.width)) {
        return false;
    }
    let v = d2[row + xx];
    return v > P.invalid && abs(v - d) > P.lr;
}

// Left-right check, step 2, and the valid rectangle. One invocation a pixel.
@compute @workgroup_size(64, 1, 1)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * P.height) {
        return;
    }
    let x = i32(i % P.width);
    let y = i32(i / P.width);
    if (x < P.x0 || x >= P.x1 || y < P.y0 || y >= P.y1) {
        disp[i] = P.invalid;
        return;
    }
    if (P.lr >= 0 && x >= P.min_x1 && x < P.max_x1) {
        let d = disp[i];
        let row = y * i32(P.width);
        if (d != P.invalid && lr_bad(row, x - (d >> 4u), d) && lr_bad(row, x - ((d + 15) >> 4u), d)) {
            disp[i] = P.invalid;
        }
    }
}

// ---- speckle filter ----

fn connected(a: u32, b: u32) -> bool {
    let da = disp[a];
    let db = disp[b];
    return db != P.invalid && abs(da - db) <= P.speckle_range;
}

@compute @workgroup_size(64, 1, 1)
fn cc_init(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * P.height) {
        return;
    }
    atomicStore(&counts[i], 0u);
    if (disp[i] == P.invalid) {
        atomicStore(&labels[i], NONE);
    } else {
        atomicStore(&labels[i], i);
    }
}

@compute @workgroup_size(64, 1, 1)
fn cc_merge(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * P.height || disp[i] == P.invalid) {
        return;
    }
    let x = i % P.width;
    let y = i / P.width;
    if (x + 1u < P.width && connected(i, i + 1u)) {
        unite(i, i + 1u);
    }
    if (y + 1u < P.height && connected(i, i + P.width)) {
        unite(i, i + P.width);
    }
}

@compute @workgroup_size(64, 1, 1)
fn cc_count(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * P.height || disp[i] == P.invalid) {
        return;
    }
    let root = find(i);
    atomicStore(&labels[i], root);
    atomicAdd(&counts[root], 1u);
}

@compute @workgroup_size(64, 1, 1)
fn cc_apply(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.width * P.height || disp[i] == P.invalid) {
        return;
    }
    let root = atomicLoad(&labels[i]);
    if (i32(atomicLoad(&counts[root])) <= P.speckle_size) {
        disp[i] = P.invalid;
    }
}

// i32 disparities -> the packed i16 image. One invocation per output word (2 pixels).
@compute @workgroup_size(64, 1, 1)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.out_stride * P.height) {
        return;
    }
    let y = i / P.out_stride;
    let x = (i % P.out_stride) * 2u;
    var word = u32(disp[y * P.width + x]) & 0xffffu;
    if (x + 1u < P.width) {
        word |= (u32(disp[y * P.width + x + 1u]) & 0xffffu) << 16u;
    }
    out16[i] = word;
}

// The disparity (i16, sign-extended) of pixel (x, y) of the packed disparity image.
fn disp_at(x: u32, y: u32) -> i32 {
    let bits = (disp16[y * P.out_stride + (x >> 1u)] >> ((x & 1u) * 16u)) & 0xffffu;
    return (i32(bits) << 16u) >> 16u;
}

// One word (4 pixels) of a u8 mask from a disparity test: kind 0 is IVVI's distance filter
// (band_lo <= d <= band_hi), kind 1 a disparity above a plane (d >= band_lo and
// 256 d > plane_a x + plane_b y + plane_c; the host bounds the coefficients so no sum
// overflows).
fn mask_word(kind: u32, gid: vec3<u32>, nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    if (i >= P.mask_stride * P.height) {
        return;
    }
    let y = i / P.mask_stride;
    let x0 = (i % P.mask_stride) * 4u;
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = x0 + k;
        if (x < P.width) {
            let d = disp_at(x, y);
            var keep = d >= P.band_lo && d <= P.band_hi;
            if (kind == 1u) {
                let t = P.plane_a * i32(x) + P.plane_b * i32(y) + P.plane_c;
                keep = d >= P.band_lo && d * 256 > t;
            }
            if (keep) {
                word |= 255u << (k * 8u);
            }
        }
    }
    mask[i] = word;
}

// IVVI's distance filter on a packed i16 disparity image: 255 where band_lo <= d <= band_hi.
@compute @workgroup_size(64, 1, 1)
fn band_mask(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    mask_word(0u, gid, nwg);
}

// A disparity above a plane (see mask_word).
@compute @workgroup_size(64, 1, 1)
fn above_plane(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    mask_word(1u, gid, nwg);
}
