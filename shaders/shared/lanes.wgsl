// The element type of kernels that work on four channels at a time when VEC4 is set (channel
// counts, strides and offsets multiples of 4) and on one otherwise.
#ifdef VEC4
alias V = vec4<f32>;
const LANES: u32 = 4u;
#else
alias V = f32;
const LANES: u32 = 1u;
#endif
