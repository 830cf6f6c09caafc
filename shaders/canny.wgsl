// Canny edges: non-maximum suppression with double threshold, then hysteresis as connected
// components (union-find with atomicMin), so the edges are exactly the candidates 8-connected
// to a strong candidate whatever the order of execution. GPU side of src/canny.rs, mirrored by
// cpu-reference/src/canny.rs.

struct Params {
    width: u32,      // pixels
    height: u32,     // pixels
    grad_stride: u32,// words per row of dx, dy (i16, 2 a word)
    u8_stride: u32,  // words per row of u8 images (4 a word)
    low: i32,        // candidates: magnitude > low
    high: i32,       // strong: magnitude > high
    l2: u32,         // 1: dx² + dy², else |dx| + |dy|
    _pad: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read> aux: array<u32>;
@group(0) @binding(4) var<storage, read_write> labels: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> flag: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> mag_out: array<u32>;
@group(0) @binding(7) var<storage, read> mag_in: array<u32>;

const TG22: i32 = 13573; // tan(22.5°) in Q15, as OpenCV
const NONE: u32 = 0xffffffffu;

#import dispatch
#import union_find

fn lane16(w: u32, x: u32) -> i32 {
    return i32(((w >> ((x & 1u) * 16u)) & 0xffffu) << 16u) >> 16u;
}

// Packs separate i16 gradients dx (src) and dy (aux) one pixel a word into dst, with their
// magnitudes into mag_out: the layout `gradients` writes. Four pixels an invocation.
@compute @workgroup_size(64, 1, 1)
fn pack_gradients(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.u8_stride;
    let y = inv / P.u8_stride;
    if (y >= P.height) {
        return;
    }
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width) {
            let i = y * P.grad_stride + (x >> 1u);
            let dx = lane16(src[i], x);
            let dy = lane16(aux[i], x);
            let p = y * P.width + x;
            dst[p] = (u32(dx) & 0xffffu) | (u32(dy) << 16u);
            mag_out[p] = u32(select(abs(dx) + abs(dy), dx * dx + dy * dy, P.l2 == 1u));
        }
    }
}

fn pixel(x: i32, y: i32) -> i32 {
    let xc = u32(clamp(x, 0, i32(P.width) - 1));
    let yc = u32(clamp(y, 0, i32(P.height) - 1));
    return i32((src[yc * P.u8_stride + (xc >> 2u)] >> ((xc & 3u) * 8u)) & 255u);
}

// Sobel 3x3 with a replicated border straight from the u8 image (src): gradients packed one
// pixel a word (dx low 16 bits, dy high) into dst, magnitudes into mag_out. Four pixels an
// invocation.
@compute @workgroup_size(64, 1, 1)
fn gradients(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.u8_stride;
    let y = i32(inv / P.u8_stride);
    if (y >= i32(P.height)) {
        return;
    }
    for (var k = 0u; k < 4u; k++) {
        let xu = wx * 4u + k;
        if (xu < P.width) {
            let x = i32(xu);
            let a = pixel(x - 1, y - 1);
            let b = pixel(x, y - 1);
            let c = pixel(x + 1, y - 1);
            let d = pixel(x - 1, y);
            let f = pixel(x + 1, y);
            let g = pixel(x - 1, y + 1);
            let h = pixel(x, y + 1);
            let i = pixel(x + 1, y + 1);
            let dx = (c - a) + 2 * (f - d) + (i - g);
            let dy = (g - a) + 2 * (h - b) + (i - c);
            let p = u32(y) * P.width + xu;
            dst[p] = (u32(dx) & 0xffffu) | (u32(dy) << 16u);
            mag_out[p] = u32(select(abs(dx) + abs(dy), dx * dx + dy * dy, P.l2 == 1u));
        }
    }
}

fn mag_at(x: i32, y: i32) -> i32 {
    if (x < 0 || y < 0 || x >= i32(P.width) || y >= i32(P.height)) {
        return 0;
    }
    return i32(mag_in[u32(y) * P.width + u32(x)]);
}

// Class of (x, y) from packed gradients (src) and magnitudes (mag_in).
fn class_from_mag(x: i32, y: i32) -> u32 {
    let p = u32(y) * P.width + u32(x);
    let m = i32(mag_in[p]);
    if (m <= P.low) {
        return 0u;
    }
    let gw = src[p];
    let xs = i32(gw << 16u) >> 16u;
    let ys = i32(gw) >> 16u;
    let ax = abs(xs);
    let ay = abs(ys) << 15u;
    let tg22x = ax * TG22;
    var keep = false;
    if (ay < tg22x) {
        keep = m > mag_at(x - 1, y) && m >= mag_at(x + 1, y);
    } else {
        let tg67x = tg22x + (ax << 16u);
        if (ay > tg67x) {
            keep = m > mag_at(x, y - 1) && m >= mag_at(x, y + 1);
        } else {
            let s = select(1, -1, (xs ^ ys) < 0);
            keep = m > mag_at(x - s, y - 1) && m > mag_at(x + s, y + 1);
        }
    }
    if (!keep) {
        return 0u;
    }
    return select(1u, 3u, m > P.high);
}

// Classes (u8 packed, dst) from gradients (src) and magnitudes; also starts hysteresis: each
// candidate labelled with its own index, others NONE, flags cleared. Four pixels an invocation.
@compute @workgroup_size(64, 1, 1)
fn classify_label(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.u8_stride;
    let y = inv / P.u8_stride;
    if (y >= P.height) {
        return;
    }
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width) {
            let c = class_from_mag(i32(x), i32(y));
            word = word | (c << (8u * k));
            let p = y * P.width + x;
            atomicStore(&labels[p], select(NONE, p, c != 0u));
            atomicStore(&flag[p], 0u);
        }
    }
    dst[y * P.u8_stride + wx] = word;
}

fn class_at(x: u32, y: u32) -> u32 {
    return (src[y * P.u8_stride + (x >> 2u)] >> ((x & 3u) * 8u)) & 255u;
}

// Labels: each candidate its own index, others NONE; flags cleared. src = classes.
@compute @workgroup_size(64, 1, 1)
fn labels_init(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let p = linear(gid, nwg);
    if (p >= P.width * P.height) {
        return;
    }
    let c = class_at(p % P.width, p / P.width);
    atomicStore(&labels[p], select(NONE, p, c != 0u));
    atomicStore(&flag[p], 0u);
}

// Joins every candidate with its candidate neighbours above and to the left (8-connectivity).
// Four pixels (one class word) an invocation.
@compute @workgroup_size(64, 1, 1)
fn labels_union(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.u8_stride;
    let y = inv / P.u8_stride;
    if (y >= P.height || src[y * P.u8_stride + wx] == 0u) {
        return;
    }
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width && class_at(x, y) != 0u) {
            join_neighbours(x, y);
        }
    }
}

fn join_neighbours(x: u32, y: u32) {
    let p = y * P.width + x;
    if (x > 0u && class_at(x - 1u, y) != 0u) {
        unite(p, p - 1u);
    }
    if (y > 0u) {
        let q = p - P.width;
        if (x > 0u && class_at(x - 1u, y - 1u) != 0u) {
            unite(p, q - 1u);
        }
        if (class_at(x, y - 1u) != 0u) {
            unite(p, q);
        }
        if (x + 1u < P.width && class_at(x + 1u, y - 1u) != 0u) {
            unite(p, q + 1u);
        }
    }
}

// Flags the root of every strong candidate. Four pixels an invocation.
@compute @workgroup_size(64, 1, 1)
fn mark_strong(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.u8_stride;
    let y = inv / P.u8_stride;
    if (y >= P.height || src[y * P.u8_stride + wx] == 0u) {
        return;
    }
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width && class_at(x, y) == 3u) {
            atomicOr(&flag[find(y * P.width + x)], 1u);
        }
    }
}

// 255 on candidates whose component holds a strong one. One invocation per output word.
@compute @workgroup_size(64, 1, 1)
fn edges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let inv = linear(gid, nwg);
    let wx = inv % P.u8_stride;
    let y = inv / P.u8_stride;
    if (y >= P.height) {
        return;
    }
    var word = 0u;
    for (var k = 0u; k < 4u; k++) {
        let x = wx * 4u + k;
        if (x < P.width) {
            let p = y * P.width + x;
            if (atomicLoad(&labels[p]) != NONE && atomicLoad(&flag[find(p)]) != 0u) {
                word = word | (255u << (8u * k));
            }
        }
    }
    dst[y * P.u8_stride + wx] = word;
}
