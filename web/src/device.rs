//! The page's WebGPU device: one device for the network and the point-cloud view, with
//! every limit the adapter grants (`GpuContext::request_device`; a browser gives WebGPU's
//! defaults unless asked for more).

use crate::point_cloud::PointCloudView;
use dcirnet::{DepthCompleter, Error, GpuContext, KernelProfile, Result};

/// What the page says when the browser has no WebGPU.
const NO_WEBGPU: &str = "This browser has no WebGPU: use a recent Chrome or Edge (or Firefox \
     with WebGPU enabled), on a machine whose GPU driver it allows";

/// The page's WebGPU objects. The instance must outlive the device: when the browser collects
/// it, Dawn loses the device ("A valid external Instance reference no longer exists").
pub struct Gpu {
    /// The network's context on the device.
    pub ctx: GpuContext,
    /// The point-cloud view, on the same device.
    pub view: PointCloudView,
    /// Kept alive, see above.
    pub instance: wgpu::Instance,
}

/// Opens WebGPU: the network's context and a `view`-sized point-cloud view on one device.
pub async fn open(view: (u32, u32)) -> Result<Gpu> {
    if !wgpu::util::is_browser_webgpu_supported().await {
        return Err(Error::NoAdapter(NO_WEBGPU.into()));
    }
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::BROWSER_WEBGPU;
    let instance = wgpu::Instance::new(desc);
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        })
        .await
        .map_err(|e| Error::NoAdapter(format!("{NO_WEBGPU} ({e})")))?;
    let info = adapter.get_info();
    let (device, queue) = GpuContext::request_device(&adapter).await?;
    // A lost device (a driver reset, a watchdog) fails whatever runs next with a vaguer error:
    // say why in the console, where the page's one sentence cannot.
    device.set_device_lost_callback(|reason, message| {
        web_sys::console::error_1(&format!("WebGPU device lost ({reason:?}): {message}").into());
    });
    device.on_uncaptured_error(std::sync::Arc::new(|e: wgpu::Error| {
        web_sys::console::error_1(&format!("WebGPU error: {e}").into());
    }));
    DepthCompleter::check_device(&device)?;
    let view = PointCloudView::new(&device, (view.0.max(1), view.1.max(1)));
    Ok(Gpu {
        // The GPU profile, on CPU adapters too: the CPU profile's unrolled GEMM bodies, tuned for
        // lavapipe, made SwiftShader's GPU process grow past 12 GB while compiling them (page
        // `?profile=cpu` forces them).
        ctx: GpuContext::from_device(device, queue, Some(info), Some(KernelProfile::Gpu)),
        view,
        instance,
    })
}
