//! [`DepthCompleter`]: DCIRNet prepared for one camera-frame size on one device. It records the
//! whole inference into a host's command encoder (embedding in a wgpu renderer) or runs it and
//! waits (command line, tests). Both paths share every kernel, so they agree bit for bit.

use crate::context::{GpuContext, KernelProfile};
use crate::error::{Error, Result};
use crate::graph::{
    check_limits, DeviceTraits, Graph, Layout, PreparedGraph, TensorId, WarmUpEvent, WarmUpStep,
};
use crate::io::input::DepthRange;
use crate::model::DcirNet;
use crate::net_size::{self, NetSizeSource, SizeReduction};
use crate::ops::prepare_input::prepare_input;
use crate::ops::resize::resize;
use crate::warning::Warning;
use texture_io::TextureIo;

pub mod texture_io;

/// How to prepare a [`DepthCompleter`].
///
/// By default the network runs at the size the model was trained at
/// ([`DcirNet::default_net_size`], 240×320 for the bundled model) whatever the frame's size, and
/// the result is resized back to the frame:
///
/// ```
/// # fn main() -> dcirnet::Result<()> {
/// # let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
/// use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, GpuContext};
/// let net = DcirNet::open(&dir.join("assets/dcirnet-tiny.safetensors"))?;
/// assert_eq!(net.default_net_size(), Some((240, 320)));
/// // A RealSense D435's native 1280×720 frame: the network runs at 240×320.
/// let completer = DepthCompleter::new(&GpuContext::new()?, &net, &CompleterOptions::new(720, 1280))?;
/// assert_eq!(completer.net_size(), (240, 320));
/// assert!(completer.size_reduction().is_none());
/// // Another size (height, width) is asked for with `net_size`.
/// let options = CompleterOptions { net_size: Some((480, 640)), ..CompleterOptions::new(720, 1280) };
/// # let _ = options;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct CompleterOptions {
    /// Camera-frame size (height, width): the size of the inputs and of the output.
    pub frame: (usize, usize),
    /// The size the network runs at (height, width); the frame is resampled to it (nearest) and
    /// the result back (bilinear). `None`: the size the model was trained at
    /// ([`DcirNet::default_net_size`]), else (weights that do not say) the frame's size; a
    /// default that passes the device's limits is reduced, keeping its aspect
    /// ([`DepthCompleter::size_reduction`]). A size given here is used as it is, or refused
    /// with the tensor and limit it passes.
    pub net_size: Option<(usize, usize)>,
    /// Raw depths outside this range are treated as missing.
    pub depth_range: DepthRange,
    /// Also read back α, β and φ (network size), for debugging.
    pub debug_outputs: bool,
    /// Force a kernel profile (default: the context's).
    pub profile: Option<KernelProfile>,
    /// f16 storage (default off): the GEMM weights and the backbone's activations that only GEMMs
    /// and the attention read are stored as f16, halving their bytes; the residual stream, every
    /// other tensor and every sum stay f32. Needs the GPU profile and a device with
    /// `SHADER_F16`; its error against the reference is measured by `cargo xtask gpu-check`
    /// (notes/gpu-kernels.md).
    pub f16_storage: bool,
}

impl CompleterOptions {
    /// Defaults for a frame of `height × width`.
    pub fn new(height: usize, width: usize) -> Self {
        CompleterOptions {
            frame: (height, width),
            net_size: None,
            depth_range: DepthRange::ANY,
            debug_outputs: false,
            profile: None,
            f16_storage: false,
        }
    }

    /// Defaults for a frame of `height × width`, with the network run at that size too
    /// (benchmarks, evaluation protocols).
    pub fn at_frame_size(height: usize, width: usize) -> Self {
        CompleterOptions {
            net_size: Some((height, width)),
            ..Self::new(height, width)
        }
    }
}

/// What a run returns: frame-size maps, row-major, metres.
#[derive(Clone, Debug)]
pub struct Completion {
    /// The completed (refined) depth D_ref, resized to the frame.
    pub depth: Vec<f32>,
    /// The coarse depth D0, resized to the frame.
    pub coarse: Vec<f32>,
    /// α, β, φ at the network size (`[H·W·3]` each), when asked for.
    pub debug: Option<[Vec<f32>; 3]>,
    /// What the caller should know about this frame: [`Warning::NoValidDepth`] (filled in by
    /// [`DepthCompleter::complete`], which sees the raw depth; not by
    /// [`DepthCompleter::read_results`] after texture inputs) and [`Warning::NonFiniteOutput`].
    pub warnings: Vec<Warning>,
}

/// The inputs of one frame, for [`DepthCompleter::encode`]: the host's textures, or the
/// completer's own input buffers already filled.
///
/// With textures, the copy into the input buffers is recorded in the same encoder (one small
/// compute pass; the views may change from frame to frame). The texture path is shown on
/// [`DepthCompleter`]; the buffer path, which is what [`DepthCompleter::complete`] does:
///
/// ```
/// # fn main() -> dcirnet::Result<()> {
/// # let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/tiny_weights.safetensors");
/// use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, FrameInput, GpuContext};
/// let ctx = GpuContext::new()?;
/// let (h, w) = (126, 224);
/// let completer = DepthCompleter::new(&ctx, &DcirNet::open(&weights)?, &CompleterOptions::new(h, w))?;
/// // RGB bytes and raw depth in metres (0 = missing) queued into the input buffers...
/// completer.write_inputs(&vec![128; h * w * 3], &vec![0.8; h * w])?;
/// let mut encoder = ctx.device().create_command_encoder(&Default::default());
/// // ... then recorded with no texture at all.
/// completer.encode(&mut encoder, FrameInput::Buffers, None)?;
/// let out = completer.read_results(encoder)?; // submits and waits
/// assert_eq!(out.depth.len(), h * w);
/// # Ok(()) }
/// ```
pub enum FrameInput<'a> {
    /// RGB as an `Rgba8Unorm` or `Rgba8UnormSrgb` texture view (set `srgb` for the latter) and
    /// raw depth as an `R32Float` view, both of the frame size and with `TEXTURE_BINDING` usage.
    Textures {
        rgb: &'a wgpu::TextureView,
        srgb: bool,
        depth: &'a wgpu::TextureView,
    },
    /// The inputs were already written with [`DepthCompleter::write_inputs`] (or the host copied
    /// into [`DepthCompleter::input_buffers`]).
    Buffers,
}

/// DCIRNet ready to run on frames of one size, on a device that the host owns (or on a
/// [`GpuContext`] of dcirnet's own, [`DepthCompleter::new`]).
///
/// A renderer asks for [`DepthCompleter::required_features`] and
/// [`DepthCompleter::required_limits`] when it creates its device, prepares the completer once
/// (weights upload, pipelines), and every frame records the whole inference into its own
/// command encoder with [`DepthCompleter::encode`] (no submit, no wait), then samples the
/// `R32Float` output texture in its own passes. [`DepthCompleter::complete`] is the blocking
/// helper for simple callers (the command line); both paths give the same bits.
/// `examples/headless_render` is a whole renderer built this way.
///
/// ```
/// # fn main() -> dcirnet::Result<()> {
/// # let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/tiny_weights.safetensors");
/// use dcirnet::wgpu::{self, util::DeviceExt};
/// use dcirnet::{CompleterOptions, DcirNet, DepthCompleter, FrameInput};
/// // The host's device, with what dcirnet needs added to the host's own needs.
/// let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
/// let adapter = pollster::block_on(instance.request_adapter(&Default::default())).expect("an adapter");
/// let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
///     required_features: DepthCompleter::required_features(),
///     required_limits: DepthCompleter::required_limits(),
///     ..Default::default()
/// }))
/// .expect("a device");
///
/// // Once: the network prepared for 224×126 frames, and the texture it writes.
/// let (w, h) = (224u32, 126u32);
/// let net = DcirNet::open(&weights)?;
/// let options = CompleterOptions::new(h as usize, w as usize);
/// let completer = DepthCompleter::from_device(&device, &queue, Some(adapter.get_info()), &net, &options)?;
/// let completed = completer.create_output_texture(&device); // R32Float, DepthCompleter::output_usages()
///
/// // Every frame: the host's RGB (Rgba8Unorm) and raw depth (R32Float, metres) textures...
/// let texture = |format, bytes: &[u8]| {
///     let size = wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 };
///     let usage = wgpu::TextureUsages::TEXTURE_BINDING;
///     let desc = wgpu::TextureDescriptor { label: None, size, mip_level_count: 1, sample_count: 1,
///         dimension: wgpu::TextureDimension::D2, format, usage, view_formats: &[] };
///     device.create_texture_with_data(&queue, &desc, Default::default(), bytes)
/// };
/// let rgb = texture(wgpu::TextureFormat::Rgba8Unorm, &vec![128; (w * h * 4) as usize]);
/// let depth = vec![0.8f32; (w * h) as usize];
/// let raw = texture(wgpu::TextureFormat::R32Float, bytemuck::cast_slice(&depth));
/// // ... recorded into the host's encoder, with the host's own passes after it.
/// let mut encoder = device.create_command_encoder(&Default::default());
/// completer.encode(
///     &mut encoder,
///     FrameInput::Textures {
///         rgb: &rgb.create_view(&Default::default()),
///         srgb: false,
///         depth: &raw.create_view(&Default::default()),
///     },
///     Some(&completed.create_view(&Default::default())),
/// )?;
/// // (a render pass sampling `completed` goes here)
/// queue.submit([encoder.finish()]);
///
/// // Simple callers: one blocking call on bytes and metres.
/// let out = completer.complete(&vec![128; (w * h * 3) as usize], &depth)?;
/// assert_eq!(out.depth.len(), (w * h) as usize);
/// # Ok(()) }
/// ```
pub struct DepthCompleter {
    ctx: GpuContext,
    graph: PreparedGraph,
    rgb255: TensorId,
    depth_in: TensorId,
    depth_out: TensorId,
    coarse_out: TensorId,
    debug: Option<[TensorId; 3]>,
    options: CompleterOptions,
    net_size: (usize, usize),
    size_reduction: Option<SizeReduction>,
    textures: TextureIo,
}

/// The graph of one completer at one network size, before it is prepared on the device.
struct Built {
    graph: Graph,
    rgb255: TensorId,
    depth_in: TensorId,
    depth_out: TensorId,
    coarse_out: TensorId,
    debug: Option<[TensorId; 3]>,
}

/// The graph a [`DepthCompleter`] runs for `options` with the network at `net_size` and the
/// kernels of `profile`, planned for a device with `traits`, before it is prepared on a
/// device: building it needs none. For listing what a run dispatches.
pub fn inference_graph(
    net: &DcirNet,
    options: &CompleterOptions,
    profile: KernelProfile,
    net_size: (usize, usize),
    traits: DeviceTraits,
) -> Result<Graph> {
    Ok(build(profile, net, options, net_size, traits)?.graph)
}

/// The whole inference of `options.frame` frames with the network at `(h, w)`, planned for a
/// device with `traits`.
fn build(
    profile: KernelProfile,
    net: &DcirNet,
    options: &CompleterOptions,
    (h, w): (usize, usize),
    traits: DeviceTraits,
) -> Result<Built> {
    let (fh, fw) = options.frame;
    let mut g = Graph::new(profile);
    g.set_device_traits(traits);
    g.set_f16_storage(options.f16_storage)?;
    g.set_stage("input");
    let rgb255 = g.input("rgb", &[fh * fw, 3]);
    let depth_in = g.input("depth_raw", &[fh * fw]);
    let inputs = prepare_input(
        &mut g,
        rgb255,
        depth_in,
        (fh, fw),
        (h, w),
        options.depth_range,
    )?;
    g.reshape(inputs.rgb, &[h, w, 3], Layout::Hwc)?;
    g.reshape(inputs.depth, &[h, w, 1], Layout::Hwc)?;
    let t = net.build(&mut g, inputs.rgb, inputs.depth, (h, w))?;
    g.set_stage("output");
    let depth_out = resize(&mut g, t.d_ref, (fh, fw), None, "output.depth")?;
    let coarse_out = resize(&mut g, t.d0, (fh, fw), None, "output.coarse")?;
    g.mark_output(depth_out);
    g.mark_output(coarse_out);
    let debug = options.debug_outputs.then_some([t.alpha, t.beta, t.phi]);
    for d in debug.iter().flatten() {
        g.mark_output(*d);
    }
    Ok(Built {
        graph: g,
        rgb255,
        depth_in,
        depth_out,
        coarse_out,
        debug,
    })
}

impl DepthCompleter {
    /// Features a host device must have: none beyond WebGPU's.
    pub fn required_features() -> wgpu::Features {
        wgpu::Features::empty()
    }

    /// Limits a host device must have: WebGPU's defaults (128 MiB storage bindings, 256 MiB
    /// buffers, 8 storage buffers per stage). Large network sizes need larger bindings: a default
    /// size past the device's limits is reduced ([`DepthCompleter::size_reduction`]), a size
    /// asked for is refused with the tensor's name when the completer is prepared.
    pub fn required_limits() -> wgpu::Limits {
        wgpu::Limits::default()
    }

    /// Usages of the output texture that [`DepthCompleter::encode`] writes: storage (written by
    /// the completer), sampling and copies (what a renderer does with it).
    pub fn output_usages() -> wgpu::TextureUsages {
        wgpu::TextureUsages::STORAGE_BINDING
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC
    }

    /// Checks that `device` has what dcirnet needs.
    pub fn check_device(device: &wgpu::Device) -> Result<()> {
        let have = device.limits();
        let need = Self::required_limits();
        let mut missing = Vec::new();
        if have.max_storage_buffer_binding_size < need.max_storage_buffer_binding_size {
            missing.push(format!(
                "max_storage_buffer_binding_size {} < {}",
                have.max_storage_buffer_binding_size, need.max_storage_buffer_binding_size
            ));
        }
        if have.max_storage_buffers_per_shader_stage < need.max_storage_buffers_per_shader_stage {
            missing.push(format!(
                "max_storage_buffers_per_shader_stage {} < {}",
                have.max_storage_buffers_per_shader_stage,
                need.max_storage_buffers_per_shader_stage
            ));
        }
        if have.max_compute_invocations_per_workgroup < 256
            || have.max_compute_workgroup_size_x < 256
        {
            missing.push("256 invocations per workgroup".into());
        }
        if have.max_compute_workgroup_storage_size < need.max_compute_workgroup_storage_size {
            missing.push(format!(
                "max_compute_workgroup_storage_size {} < {}",
                have.max_compute_workgroup_storage_size, need.max_compute_workgroup_storage_size
            ));
        }
        if missing.is_empty() {
            Ok(())
        } else {
            Err(Error::MissingCapability(missing.join("; ")))
        }
    }

    /// Prepares `net` on a host's device and queue (both are cheap clones). `adapter` lets the
    /// kernel profile follow the adapter type (CPU adapters get the register-blocked kernels).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn from_device(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        adapter: Option<wgpu::AdapterInfo>,
        net: &DcirNet,
        options: &CompleterOptions,
    ) -> Result<Self> {
        Self::check_device(device)?;
        let ctx = GpuContext::from_device(device.clone(), queue.clone(), adapter, options.profile);
        Self::new(&ctx, net, options)
    }

    /// Prepares `net` on `ctx`: builds the graph, plans memory, uploads weights, creates every
    /// pipeline and bind group. Blocks on [`DepthCompleter::new_async`]; not on the web.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn new(ctx: &GpuContext, net: &DcirNet, options: &CompleterOptions) -> Result<Self> {
        pollster::block_on(Self::new_async(ctx, net, options))
    }

    /// [`DepthCompleter::new`], awaited: the way on the web, where a device reports its errors
    /// through the browser's event loop. A browser's device has what its adapter granted: a
    /// kernel that needs more is refused here, with the limit it passes.
    pub async fn new_async(
        ctx: &GpuContext,
        net: &DcirNet,
        options: &CompleterOptions,
    ) -> Result<Self> {
        let ctx = match options.profile {
            Some(p) if p != ctx.profile() => ctx.with_profile(p),
            _ => ctx.clone(),
        };
        let (fh, fw) = options.frame;
        let (start, source) =
            NetSizeSource::choose(options.net_size, net.default_net_size(), options.frame);
        if fh == 0 || fw == 0 || start.0 == 0 || start.1 == 0 {
            return Err(Error::Shape(format!(
                "frame {fh}x{fw} or network size {}x{} is empty",
                start.0, start.1
            )));
        }
        let limits = ctx.device().limits();
        let traits = DeviceTraits::of(ctx.device());
        let (built, net_size, size_reduction) = net_size::fit(start, source, |size| {
            let built = build(ctx.profile(), net, options, size, traits)?;
            check_limits(&built.graph, &limits)?;
            Ok(built)
        })?;
        let graph = PreparedGraph::new_async(&ctx, &built.graph, "dcirnet").await?;
        let textures = TextureIo::new(&ctx, (fw as u32, fh as u32))?;
        Ok(DepthCompleter {
            ctx,
            graph,
            rgb255: built.rgb255,
            depth_in: built.depth_in,
            depth_out: built.depth_out,
            coarse_out: built.coarse_out,
            debug: built.debug,
            options: options.clone(),
            net_size,
            size_reduction,
            textures,
        })
    }

    /// Compiles every kernel ahead of the first frame, calling `progress` as each one starts and
    /// ends (see [`PreparedGraph::warm_up`]). Optional: without it the first frame compiles
    /// them, with no sign of life. On lavapipe with an empty shader cache this is where the first
    /// run's time goes; a host can show how many of how many are done.
    ///
    /// ```no_run
    /// # fn main() -> dcirnet::Result<()> {
    /// # let ctx = dcirnet::GpuContext::new()?;
    /// # let net = dcirnet::DcirNet::open("assets/dcirnet-tiny.safetensors".as_ref())?;
    /// let completer = dcirnet::DepthCompleter::new(&ctx, &net, &dcirnet::CompleterOptions::new(240, 320))?;
    /// completer.warm_up(|event| {
    ///     if let dcirnet::graph::WarmUpEvent::Done(step) = event {
    ///         eprintln!("compiling GPU kernels {}/{}", step.done, step.total);
    ///     }
    /// })?;
    /// # Ok(()) }
    /// ```
    #[cfg(not(target_arch = "wasm32"))]
    pub fn warm_up(&self, progress: impl FnMut(WarmUpEvent<'_>)) -> Result<Vec<WarmUpStep>> {
        self.graph.warm_up(&self.ctx, progress)
    }

    /// [`DepthCompleter::warm_up`], awaited between kernels, on this device only.
    pub async fn warm_up_async(
        &self,
        progress: impl FnMut(WarmUpEvent<'_>),
    ) -> Result<Vec<WarmUpStep>> {
        self.graph.warm_up_async(&self.ctx, progress).await
    }

    /// The size (height, width) the network runs at: the one asked for in
    /// [`CompleterOptions::net_size`], else the model's ([`DcirNet::default_net_size`]) or the
    /// frame's, reduced where the device needed it.
    pub fn net_size(&self) -> (usize, usize) {
        self.net_size
    }

    /// Why the network runs at a smaller size than its default, when it does (the default
    /// passed a device limit); its `Display` is one line for a log.
    pub fn size_reduction(&self) -> Option<&SizeReduction> {
        self.size_reduction.as_ref()
    }

    /// The prepared graph (memory plan, pipeline count, nodes for timing).
    pub fn graph(&self) -> &PreparedGraph {
        &self.graph
    }

    /// The context it runs on.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The options it was prepared with.
    pub fn options(&self) -> &CompleterOptions {
        &self.options
    }

    /// The input buffers (RGB as 0..255 values in f32 `[H·W·3]`, raw depth in metres `[H·W]`),
    /// as (buffer, offset, bytes), for hosts that fill them with their own copies.
    pub fn input_buffers(&self) -> Result<[(&wgpu::Buffer, u64, u64); 2]> {
        Ok([
            self.graph.buffer_of(self.rgb255)?,
            self.graph.buffer_of(self.depth_in)?,
        ])
    }

    /// Queues writes of one frame: RGB bytes `[H·W·3]` and raw depth in metres `[H·W]`.
    pub fn write_inputs(&self, rgb: &[u8], depth: &[f32]) -> Result<()> {
        let (fh, fw) = self.options.frame;
        if rgb.len() != fh * fw * 3 || depth.len() != fh * fw {
            return Err(Error::Shape(format!(
                "the completer was prepared for {fh}x{fw} frames; got {} RGB bytes and {} depths",
                rgb.len(),
                depth.len()
            )));
        }
        let rgb: Vec<f32> = rgb.iter().map(|&v| v as f32).collect();
        self.graph
            .write_input(self.ctx.queue(), self.rgb255, &rgb)?;
        self.graph
            .write_input(self.ctx.queue(), self.depth_in, depth)
    }

    /// Records the whole inference into `encoder` and writes the completed depth into `output`
    /// (an `R32Float` view of the frame size with [`DepthCompleter::output_usages`]). No submit,
    /// no wait.
    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        input: FrameInput<'_>,
        output: Option<&wgpu::TextureView>,
    ) -> Result<()> {
        let device = self.ctx.device();
        if let FrameInput::Textures { rgb, srgb, depth } = input {
            let [rgb_buf, depth_buf] = self.input_buffers()?;
            self.textures
                .encode_inputs(device, encoder, (rgb, srgb), depth, rgb_buf, depth_buf);
        }
        self.graph.encode(encoder);
        if let Some(view) = output {
            self.textures.encode_output(
                device,
                encoder,
                self.graph.buffer_of(self.depth_out)?,
                view,
            );
        }
        Ok(())
    }

    /// A texture for [`DepthCompleter::encode`]'s output, of the frame size.
    pub fn create_output_texture(&self, device: &wgpu::Device) -> wgpu::Texture {
        let (h, w) = self.options.frame;
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some("dcirnet/completed-depth"),
            size: wgpu::Extent3d {
                width: w as u32,
                height: h as u32,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Float,
            usage: Self::output_usages(),
            view_formats: &[],
        })
    }

    /// Whether `format` can be the RGB texture of [`FrameInput::Textures`].
    pub fn rgb_format_supported(format: wgpu::TextureFormat) -> bool {
        texture_io::rgb_format_supported(format)
    }

    /// Runs one frame and waits: RGB bytes `[H·W·3]` and raw depth in metres `[H·W]`.
    /// Blocks on [`DepthCompleter::complete_async`]; not on the web.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn complete(&self, rgb: &[u8], depth: &[f32]) -> Result<Completion> {
        pollster::block_on(self.complete_async(rgb, depth))
    }

    /// [`DepthCompleter::complete`], awaited: resolves when the results are read back.
    pub async fn complete_async(&self, rgb: &[u8], depth: &[f32]) -> Result<Completion> {
        self.write_inputs(rgb, depth)?;
        let mut encoder =
            self.ctx
                .device()
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("dcirnet"),
                });
        self.encode(&mut encoder, FrameInput::Buffers, None)?;
        let mut out = self.read_results_async(encoder).await?;
        let range = self.options.depth_range;
        if !depth.iter().any(|&d| range.contains(d)) {
            out.warnings.insert(
                0,
                Warning::NoValidDepth {
                    pixels: depth.len(),
                },
            );
        }
        Ok(out)
    }

    /// Submits `encoder` (already holding this completer's work) and reads the results back.
    /// Blocks on [`DepthCompleter::read_results_async`]; not on the web.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn read_results(&self, encoder: wgpu::CommandEncoder) -> Result<Completion> {
        pollster::block_on(self.read_results_async(encoder))
    }

    /// [`DepthCompleter::read_results`], awaited.
    pub async fn read_results_async(&self, encoder: wgpu::CommandEncoder) -> Result<Completion> {
        let mut wanted = vec![self.depth_out, self.coarse_out];
        if let Some(d) = self.debug {
            wanted.extend(d);
        }
        let mut got = self
            .graph
            .read_back_async(&self.ctx, encoder, &wanted)
            .await?
            .into_iter();
        let depth = got.next().unwrap_or_default();
        let coarse = got.next().unwrap_or_default();
        let debug = self.debug.map(|_| {
            [
                got.next().unwrap_or_default(),
                got.next().unwrap_or_default(),
                got.next().unwrap_or_default(),
            ]
        });
        let non_finite = depth.iter().filter(|d| !d.is_finite()).count();
        let warnings = if non_finite > 0 {
            vec![Warning::NonFiniteOutput {
                pixels: non_finite,
                of: depth.len(),
            }]
        } else {
            Vec::new()
        };
        Ok(Completion {
            depth,
            coarse,
            debug,
            warnings,
        })
    }
}
