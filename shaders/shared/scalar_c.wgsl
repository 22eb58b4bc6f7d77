// C of the GPU profile's GEMM kernels (gemm_gpu, gemm_split_k), binding 5, one value an entry:
// f32, or with C_F16 (f16 storage) f16, rounded from the f32 result as it is stored.
#ifdef C_F16
alias CT = f16;
#else
alias CT = f32;
#endif
@group(0) @binding(5) var<storage, read_write> c: array<CT>;
