// Template matching: the window sums S1 = ΣI, S2 = ΣI², X = ΣT·I of every template of a
// group (equal sizes, stacked) at every valid position, then the score of the method. The
// GPU side of src/correlation.rs, mirrored by cpu-reference/src/correlation.rs (see its
// module docs for the definition). Integers only; 64-bit values are vec2<u32> (lo, hi).
// Two layouts of the same sums: `match_group`, one invocation per (template, output pixel),
// and `match_tiles`, one workgroup per (template, 8x8 output block) through workgroup memory.

struct Params {
    img_w: u32,    // pixels
    img_h: u32,
    img_stride: u32, // words per image row (u8, 4 a word)
    tw: u32,       // template size, pixels
    th: u32,
    t_stride: u32, // words per template row
    out_w: u32,    // img_w - tw + 1
    out_h: u32,    // img_h - th + 1
    count: u32,    // templates in the group
    method: u32,   // 0..5 as OpenCV's TM_* numbers
    masked: u32,   // 1: every template has a mask
    _pad: u32,
}

const SCORE_ONE: u32 = 32768u;

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> img: array<u32>;
@group(0) @binding(2) var<storage, read> templ: array<u32>;
@group(0) @binding(3) var<storage, read> mask: array<u32>;
// Per template: n, t1, t2, (n t2 - t1²) lo, hi, then padding to 8 words.
@group(0) @binding(4) var<storage, read> tconst: array<u32>;
@group(0) @binding(5) var<storage, read_write> out: array<i32>;

#import dispatch

fn byte_of(word: u32, i: u32) -> u32 {
    return (word >> ((i & 3u) * 8u)) & 255u;
}

// ---- 64-bit arithmetic on (lo, hi) ----

#import u64

fn ge64(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.y > b.y || (a.y == b.y && a.x >= b.x);
}

fn is_zero(a: vec2<u32>) -> bool {
    return a.x == 0u && a.y == 0u;
}

fn shl64(a: vec2<u32>, s: u32) -> vec2<u32> {
    if (s == 0u) {
        return a;
    }
    if (s >= 64u) {
        return vec2<u32>(0u, 0u);
    }
    if (s >= 32u) {
        return vec2<u32>(0u, a.x << (s - 32u));
    }
    return vec2<u32>(a.x << s, (a.y << s) | (a.x >> (32u - s)));
}

fn bit_len(a: vec2<u32>) -> u32 {
    if (a.y != 0u) {
        return 64u - countLeadingZeros(a.y);
    }
    return 32u - countLeadingZeros(a.x);
}

// The smallest even s with a >> s < 2^31.
fn norm_shift(a: vec2<u32>) -> u32 {
    let l = bit_len(a);
    var s = 0u;
    if (l > 31u) {
        s = l - 31u;
    }
    return s + (s & 1u);
}

// Floor of the square root of v < 2^62, 32 fixed steps.
fn isqrt64(v0: vec2<u32>) -> u32 {
    var v = v0;
    var res = vec2<u32>(0u, 0u);
    var one = vec2<u32>(0u, 1u << 30u);
    for (var k = 0u; k < 32u; k++) {
        let t = add64(res, one);
        if (ge64(v, t)) {
            v = sub64(v, t);
            res = add64(shr64(res, 1u), one);
        } else {
            res = shr64(res, 1u);
        }
        one = shr64(one, 2u);
    }
    return res.x;
}

// num / d for 0 < d <= 2^31, bit by bit (64 fixed steps).
fn div64(num: vec2<u32>, d: u32) -> vec2<u32> {
    var r = 0u;
    var q = vec2<u32>(0u, 0u);
    for (var b = 0u; b < 64u; b++) {
        let bit = 63u - b;
        var nb = 0u;
        if (bit >= 32u) {
            nb = (num.y >> (bit - 32u)) & 1u;
        } else {
            nb = (num.x >> bit) & 1u;
        }
        r = (r << 1u) | nb;
        if (r >= d) {
            r -= d;
            if (bit >= 32u) {
                q.y |= 1u << (bit - 32u);
            } else {
                q.x |= 1u << bit;
            }
        }
    }
    return q;
}

// a / sqrt(b c) in Q15 (see the CPU reference's `normalised`).
fn normalised(neg: bool, a: vec2<u32>, b: vec2<u32>, c: vec2<u32>) -> i32 {
    if (is_zero(b) || is_zero(c)) {
        return 0;
    }
    let sb = norm_shift(b);
    let sc = norm_shift(c);
    let d = isqrt64(mul32(shr64(b, sb).x, shr64(c, sc).x));
    let e = (sb + sc) / 2u;
    var num = vec2<u32>(0u, 0u);
    if (e <= 16u) {
        num = shl64(a, 16u - e);
    } else {
        num = shr64(a, e - 16u);
    }
    let q2 = div64(num, d);
    var q = SCORE_ONE;
    if (q2.y == 0u && q2.x < 65535u) {
        q = min((q2.x + 1u) >> 1u, SCORE_ONE);
    }
    if (neg) {
        return -i32(q);
    }
    return i32(q);
}

fn score(method: u32, k: u32, s1: u32, s2: u32, x: u32) -> i32 {
    let n = tconst[k * 8u];
    let t1 = tconst[k * 8u + 1u];
    let t2 = tconst[k * 8u + 2u];
    let sq = t2 + s2 - 2u * x; // exact: below 2^31
    if (method == 0u) {
        return i32(sq);
    }
    if (method == 2u) {
        return i32(x);
    }
    if (method == 1u) {
        return normalised(false, vec2<u32>(sq, 0u), vec2<u32>(t2, 0u), vec2<u32>(s2, 0u));
    }
    if (method == 3u) {
        return normalised(false, vec2<u32>(x, 0u), vec2<u32>(t2, 0u), vec2<u32>(s2, 0u));
    }
    let p = mul32(n, x);
    let m = mul32(t1, s1);
    let neg = !ge64(p, m);
    var a = sub64(p, m);
    if (neg) {
        a = sub64(m, p);
    }
    if (method == 4u) {
        let q = i32(div64(add64(a, vec2<u32>(n / 2u, 0u)), n).x);
        if (neg) {
            return -q;
        }
        return q;
    }
    let b = vec2<u32>(tconst[k * 8u + 3u], tconst[k * 8u + 4u]);
    let c = sub64(mul32(n, s2), mul32(s1, s1));
    return normalised(neg, a, b, c);
}

@compute @workgroup_size(64, 1, 1)
fn match_group(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear(gid, nwg);
    let npix = P.out_w * P.out_h;
    if (i >= npix * P.count) {
        return;
    }
    let k = i / npix;
    let o = i % npix;
    let x0 = o % P.out_w;
    let y0 = o / P.out_w;
    let tbase = k * P.th * P.t_stride;
    var s1 = 0u;
    var s2 = 0u;
    var xs = 0u;
    for (var j = 0u; j < P.th; j++) {
        let trow = tbase + j * P.t_stride;
        let irow = (y0 + j) * P.img_stride;
        for (var c = 0u; c < P.tw; c++) {
            if (P.masked == 1u && byte_of(mask[trow + (c >> 2u)], c) == 0u) {
                continue;
            }
            let t = byte_of(templ[trow + (c >> 2u)], c);
            let xx = x0 + c;
            let p = byte_of(img[irow + (xx >> 2u)], xx);
            s1 += p;
            s2 += p * p;
            xs += t * p;
        }
    }
    out[i] = score(P.method, k, s1, s2, xs);
}

// The tiled layout (for hardware GPUs): one workgroup per (template, 8x8 block of output
// pixels). The template is walked in chunks of at most CHUNK x CHUNK pixels; for each chunk
// the workgroup loads the image pixels its block reads ((8 + CHUNK - 1)² at most) and the
// chunk's template and mask into workgroup memory once, and each invocation sums its window
// from there, instead of every invocation reading every pixel from the storage buffer. The
// sums are the same integers as `match_group`'s (wrapping u32 addition in any order; a
// masked-out pixel adds 0), so the scores are equal bit for bit.
const TILE: u32 = 8u;
const CHUNK: u32 = 24u;
const SPAN: u32 = 31u; // TILE + CHUNK - 1

var<workgroup> w_img: array<u32, 961>; // SPAN * SPAN
var<workgroup> w_t: array<u32, 576>;   // CHUNK * CHUNK
var<workgroup> w_m: array<u32, 576>;

@compute @workgroup_size(64, 1, 1)
fn match_tiles(
    @builtin(local_invocation_index) li: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let tiles_x = (P.out_w + TILE - 1u) / TILE;
    let ntiles = tiles_x * ((P.out_h + TILE - 1u) / TILE);
    // Workgroups laid out as `linear_groups` lays out invocations, 1 a tile here.
    let g = wid.x + wid.y * nwg.x;
    if (g >= ntiles * P.count) {
        return; // the whole workgroup: uniform
    }
    let k = g / ntiles;
    let t = g % ntiles;
    let bx = (t % tiles_x) * TILE;
    let by = (t / tiles_x) * TILE;
    let lx = li % TILE;
    let ly = li / TILE;
    // wid.z is 0 (one layer of workgroups): the bounds are the uniforms' values, but not
    // ones lavapipe can inline (see `runtime_bound`).
    let th = runtime_bound(P.th, wid);
    let tw = runtime_bound(P.tw, wid);
    let tbase = k * P.th * P.t_stride;
    let x0 = bx + lx;
    let y0 = by + ly;
    // An invocation past the output's edge (a partial block) loads and waits with the
    // others but sums nothing.
    let valid = x0 < P.out_w && y0 < P.out_h;
    var s1 = 0u;
    var s2 = 0u;
    var xs = 0u;
    for (var cy = 0u; cy < th; cy += CHUNK) {
        let ch = min(CHUNK, th - cy);
        for (var cx = 0u; cx < tw; cx += CHUNK) {
            let cw = min(CHUNK, tw - cx);
            // The image pixels the block reads for this chunk: (cw + 7) x (ch + 7).
            let sw = cw + TILE - 1u;
            let sn = sw * (ch + TILE - 1u);
            for (var e = li; e < sn; e += 64u) {
                let ix = bx + cx + e % sw;
                let iy = by + cy + e / sw;
                var v = 0u;
                if (ix < P.img_w && iy < P.img_h) {
                    v = byte_of(img[iy * P.img_stride + (ix >> 2u)], ix);
                }
                w_img[(e / sw) * SPAN + e % sw] = v;
            }
            for (var e = li; e < cw * ch; e += 64u) {
                let c = cx + e % cw;
                let trow = tbase + (cy + e / cw) * P.t_stride;
                var m = 1u;
                if (P.masked == 1u && byte_of(mask[trow + (c >> 2u)], c) == 0u) {
                    m = 0u;
                }
                w_t[(e / cw) * CHUNK + e % cw] = byte_of(templ[trow + (c >> 2u)], c);
                w_m[(e / cw) * CHUNK + e % cw] = m;
            }
            workgroupBarrier();
            if (valid) {
                for (var j = 0u; j < ch; j++) {
                    let irow = (ly + j) * SPAN + lx;
                    for (var c = 0u; c < cw; c++) {
                        let p = w_img[irow + c] * w_m[j * CHUNK + c];
                        s1 += p;
                        s2 += p * p;
                        xs += w_t[j * CHUNK + c] * p;
                    }
                }
            }
            workgroupBarrier();
        }
    }
    if (valid) {
        out[k * P.out_w * P.out_h + y0 * P.out_w + x0] = score(P.method, k, s1, s2, xs);
    }
}
