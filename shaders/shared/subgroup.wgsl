// Where an invocation sits among the subgroups of its workgroup (kernels with SUBGROUP): `main`
// sets `lanes_of` first from its builtins subgroup_id, subgroup_invocation_id and num_subgroups.
struct Lanes {
    subgroup: u32,
    lane: u32,
    subgroups: u32,
}

var<private> lanes_of: Lanes;
