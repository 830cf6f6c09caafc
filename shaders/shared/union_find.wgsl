// Union-find over a label array, safe under concurrent invocations. The importing shader
// declares `labels: array<atomic<u32>>`, each entry its own index (a root) or a smaller
// index (its parent). Links always point from the larger root to the smaller with
// atomicMin, so whatever the order of the unions, every root ends as the smallest index of
// its component: the result is the same on every backend and every schedule.

// The root of x's tree.
fn find(start: u32) -> u32 {
    var x = start;
    loop {
        let p = atomicLoad(&labels[x]);
        if (p == x) {
            return x;
        }
        x = p;
    }
    return x;
}

// Joins the trees of a and b: the larger root points at the smaller, retried from the new
// parent when another invocation re-linked that root first.
fn unite(a0: u32, b0: u32) {
    var a = a0;
    var b = b0;
    loop {
        a = find(a);
        b = find(b);
        if (a == b) {
            return;
        }
        let lo = min(a, b);
        let hi = max(a, b);
        let old = atomicMin(&labels[hi], lo);
        if (old == hi) {
            return;
        }
        a = old;
        b = lo;
    }
}
