// PISALA's row scan: per row, the edge pairs of bright runs whose half-peak width lies in the
// row's window, the strongest MAX_CANDIDATES kept. One invocation a row; with `columns` set,
// one invocation a column, each pair checked against the window of the row at its centre.
// The GPU side of src/line_edges.rs, mirrored by cpu-reference/src/line_edges.rs (see its
// module docs for the definition). Integers only.

struct Params {
    width: u32,   // pixels
    height: u32,  // pixels
    stride: u32,  // words per row of img (u8, 4 a word)
    floor: u32,   // a run's pixels exceed this response
    columns: u32, // 0: scan rows; 1: scan columns
}

const SUBPIXEL: u32 = 16u;
const MAX_CANDIDATES: u32 = 4u;
const WORDS_PER_ROW: u32 = 13u;

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var<storage, read> img: array<u32>;
@group(0) @binding(2) var<storage, read> table: array<u32>; // lo, hi a row (1/16 px)
@group(0) @binding(3) var<storage, read_write> out: array<u32>;

#import dispatch

// The pixel at position `pos` along scan line `line` (a row, or a column).
fn px(line: u32, pos: u32) -> u32 {
    var x = pos;
    var y = line;
    if (P.columns != 0u) {
        x = line;
        y = pos;
    }
    return (img[y * P.stride + (x >> 2u)] >> ((x & 3u) * 8u)) & 255u;
}

@compute @workgroup_size(64, 1, 1)
fn scan(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let y = linear(gid, nwg);
    let cols = P.columns != 0u;
    if (y >= select(P.height, P.width, cols)) {
        return;
    }
    let o = y * WORDS_PER_ROW;
    for (var k = 0u; k < WORDS_PER_ROW; k++) {
        out[o + k] = 0u;
    }
    var lo = 0u;
    var hi = 0u;
    if (!cols) {
        lo = table[2u * y];
        hi = table[2u * y + 1u];
        if (lo > hi) {
            return;
        }
    }
    let w = select(P.width, P.height, cols);
    let row = y;
    var count = 0u;
    var x = 0u;
    loop {
        if (x >= w) {
            break;
        }
        if (px(row, x) <= P.floor) {
            x++;
            continue;
        }
        let x0 = x;
        var x1 = x0;
        while (x1 + 1u < w && px(row, x1 + 1u) > P.floor) {
            x1++;
        }
        var peak = 0u;
        var sum = 0u;
        for (var k = x0; k <= x1; k++) {
            let v = px(row, k);
            peak = max(peak, v);
            sum += v;
        }
        x = x1 + 1u;
        if (x0 == 0u || x1 == w - 1u) {
            continue;
        }
        // The half-peak crossings in a second pass over the run, keeping the values around
        // them (re-reading pixels after data-dependent `while` loops miscompiled on llvmpipe
        // GL: the same load returned another lane's value).
        var i = x1 + 1u;
        var a0 = 0u;
        var b0 = 0u;
        var j = x0;
        var a1 = 0u;
        var b1 = 0u;
        var pending = false;
        var prev = px(row, x0 - 1u);
        for (var k = x0; k <= x1; k++) {
            let v = px(row, k);
            if (2u * v >= peak) {
                if (i > x1) {
                    i = k;
                    a0 = prev;
                    b0 = v;
                }
                j = k;
                a1 = v;
                pending = true;
            } else if (pending) {
                b1 = v;
                pending = false;
            }
            prev = v;
        }
        if (pending) {
            b1 = px(row, x1 + 1u);
        }
        let num0 = max(peak, 2u * a0) - 2u * a0;
        let scaled0 = SUBPIXEL * num0;
        let left = (i - 1u) * SUBPIXEL + min(scaled0 / (2u * (b0 - a0)), SUBPIXEL);
        let num1 = 2u * a1 - peak;
        let scaled1 = SUBPIXEL * num1;
        let right = j * SUBPIXEL + min(scaled1 / (2u * (a1 - b1)), SUBPIXEL);
        let width = right - left;
        var wlo = lo;
        var whi = hi;
        if (cols) {
            let mid = min((left + right) / (2u * SUBPIXEL), P.height - 1u);
            wlo = table[2u * mid];
            whi = table[2u * mid + 1u];
        }
        if (width < wlo || width > whi) {
            continue;
        }
        var pos = count;
        while (pos > 0u && sum > out[o + 3u * (pos - 1u) + 3u]) {
            pos--;
        }
        if (pos >= MAX_CANDIDATES) {
            continue;
        }
        var k = min(count, MAX_CANDIDATES - 1u);
        while (k > pos) {
            out[o + 3u * k + 1u] = out[o + 3u * (k - 1u) + 1u];
            out[o + 3u * k + 2u] = out[o + 3u * (k - 1u) + 2u];
            out[o + 3u * k + 3u] = out[o + 3u * (k - 1u) + 3u];
            k--;
        }
        out[o + 3u * pos + 1u] = left;
        out[o + 3u * pos + 2u] = right;
        out[o + 3u * pos + 3u] = sum;
        count = min(count + 1u, MAX_CANDIDATES);
    }
    out[o] = count;
}
