// The linear invocation index of a 1-D dispatch laid out as a 2-D grid of 64-wide
// workgroups (large dispatches fold into rows; see src/dispatch.rs `linear_groups`).
fn linear(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}
