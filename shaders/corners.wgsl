// Corner responses (minimum eigenvalue, Harris) over a block of Sobel gradients, the maximum
// response, and the goodFeaturesToTrack candidates: the GPU side of src/corners.rs, mirrored
// by cpu-reference/src/corners.rs. All arithmetic is exact integers (64-bit as u32 pairs);
// the candidates are appended in any order and sorted on the host.

struct Params {
    width: u32,      // pixels
    height: u32,     // pixels
    stride16: u32,   // words per row of dx, dy (i16, 2 a word)
    block: u32,      // window side, 1..7
    measure: u32,    // 0 minimum eigenvalue, 1 Harris
    k_q16: u32,      // Harris k in 1/65536
    quality_q16: u32,// quality level in 1/65536
    capacity: u32,   // candidate slots in `list`
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> dx: array<u32>;
@group(0) @binding(2) var<storage, read> dy: array<u32>;
@group(0) @binding(3) var<storage, read_write> resp: array<u32>;
@group(0) @binding(4) var<storage, read> resp_in: array<u32>;
@group(0) @binding(5) var<storage, read_write> maxv: array<atomic<u32>>;
// [count, then (raster index, score) pairs]
@group(0) @binding(6) var<storage, read_write> list: array<atomic<u32>>;

#import dispatch
#import u64

fn reflect101(i: i32, n: i32) -> i32 {
    if (n == 1) {
        return 0;
    }
    var j = i;
    loop {
        if (j < 0) {
            j = -j;
        } else if (j >= n) {
            j = 2 * (n - 1) - j;
        } else {
            break;
        }
    }
    return j;
}

fn lane16(w: u32, x: u32) -> i32 {
    return i32(((w >> ((x & 1u) * 16u)) & 0xffffu) << 16u) >> 16u;
}

// ceil(sqrt(d)) for d < 2^62: the floor root bit by bit, then one correction.
fn ceil_sqrt64(d: vec2<u32>) -> u32 {
    var r = 0u;
    for (var i = 31i; i >= 0; i = i - 1) {
        let c = r | (1u << u32(i));
        if (le64(mul32(c, c), d)) {
            r = c;
        }
    }
    let sq = mul32(r, r);
    if (sq.x != d.x || sq.y != d.y) {
        r = r + 1u;
    }
    return r;
}

fn response_of(a: i32, b: i32, c: i32) -> u32 {
    if (P.measure == 0u) {
        // (a - c)^2 + 4 b^2, then a + c - ceil(sqrt(.)).
        let d = add64(mul32(uabs(a - c), uabs(a - c)), mul32(2u * uabs(b), 2u * uabs(b)));
        let s = ceil_sqrt64(d);
        let t = u32(a + c);
        return select(0u, t - s, t > s);
    }
    let det = sub64(mul32(u32(a), u32(c)), mul32(uabs(b), uabs(b)));
    let tr = u32(a + c);
    let tr2 = mul32(tr, tr);
    // floor(tr2 * k / 65536) = (tr2 >> 16) k + ((tr2 & 0xffff) k >> 16); tr2 >> 16 < 2^40.
    let hi = shr64(tr2, 16u);
    let p0 = mul32(hi.x, P.k_q16);
    let p1 = vec2<u32>(0u, hi.y * P.k_q16);
    let ktr = add64(add64(p0, p1), vec2<u32>(((tr2.x & 0xffffu) * P.k_q16) >> 16u, 0u));
    if (le64(det, ktr)) {
        return 0u;
    }
    return shr64(sub64(det, ktr), 20u).x;
}

// One invocation a pixel: the window sums and the response.
@compute @workgroup_size(64, 1, 1)
fn response(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    let x = i32(p % P.width);
    let y = i32(p / P.width);
    let w = i32(P.width);
    let h = i32(P.height);
    let anchor = i32(P.block / 2u);
    var sa = 0i;
    var sb = 0i;
    var sc = 0i;
    for (var j = 0i; j < i32(P.block); j = j + 1) {
        let yy = u32(reflect101(y + j - anchor, h));
        for (var i = 0i; i < i32(P.block); i = i + 1) {
            let xx = u32(reflect101(x + i - anchor, w));
            let idx = yy * P.stride16 + (xx >> 1u);
            let u = lane16(dx[idx], xx);
            let v = lane16(dy[idx], xx);
            sa = sa + u * u;
            sb = sb + u * v;
            sc = sc + v * v;
        }
    }
    resp[p] = response_of(sa, sb, sc);
}

// One invocation a pixel: the maximum response.
@compute @workgroup_size(64, 1, 1)
fn maximum(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    atomicMax(&maxv[0], resp_in[p]);
}

// One invocation a pixel off the outer rows and columns: above quality x max and not below
// any of the 8 neighbours, it is appended to `list` (dropped past `capacity`, counted).
@compute @workgroup_size(64, 1, 1)
fn candidates(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    let x = p % P.width;
    let y = p / P.width;
    if (x == 0u || y == 0u || x + 1u >= P.width || y + 1u >= P.height) {
        return;
    }
    let c = resp_in[p];
    let m = atomicLoad(&maxv[0]);
    // c * 65536 > m * q, exactly.
    let lhs = vec2<u32>(c << 16u, c >> 16u);
    if (c == 0u || le64(lhs, mul32(m, P.quality_q16))) {
        return;
    }
    for (var j = 0u; j < 3u; j = j + 1u) {
        for (var i = 0u; i < 3u; i = i + 1u) {
            if (resp_in[(y + j - 1u) * P.width + x + i - 1u] > c) {
                return;
            }
        }
    }
    let slot = atomicAdd(&list[0], 1u);
    if (slot < P.capacity) {
        atomicStore(&list[1u + 2u * slot], p);
        atomicStore(&list[2u + 2u * slot], c);
    }
}
