// The linear invocation index of a 1-D dispatch laid out as a 2-D grid of 64-wide
// workgroups (large dispatches fold into rows; see src/dispatch.rs `linear_groups`).
fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}

// `bound` as a value the driver cannot see before the dispatch, for the bound of a loop that
// would otherwise read a uniform alone: `gid.z` is 0 in every 1-D dispatch (64x1x1
// workgroups, one layer of them, `linear_groups`), so the value is `bound` exactly. Mesa's
// lavapipe (22.3) inlines uniforms that bound loops, recompiling the shader with LLVM at every
// dispatch (3-8 ms each) and never freeing the variants: without this, `distance::rows` and
// `snake::field` grew a process by about 175 KB a dispatch.
fn runtime_bound(bound: u32, gid: vec3<u32>) -> u32 {
    return bound + gid.z;
}
