//! `dcirnet info`: the adapter it chooses, the kernel profile and the limits are those the
//! library's own context reports, and `DCIRNET_PROFILE` forces the profile.

mod common;

use common::cli::*;

#[test]
fn info_names_the_librarys_adapter_profile_and_limits() {
    let o = dcirnet(&["info".as_ref()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    let ctx = dcirnet::GpuContext::new().unwrap();
    let limits = ctx.device().limits();
    for line in [
        "adapters:".to_string(),
        format!("chosen: {}", ctx.adapter_summary()),
        format!("kernel profile: {}", ctx.profile()),
        format!(
            "  max_storage_buffer_binding_size: {}",
            limits.max_storage_buffer_binding_size
        ),
        format!(
            "  max_storage_buffers_per_shader_stage: {}",
            limits.max_storage_buffers_per_shader_stage
        ),
    ] {
        assert!(out.lines().any(|l| l == line), "{line:?} missing in\n{out}");
    }
}

#[test]
fn dcirnet_profile_forces_the_kernel_profile() {
    for profile in ["cpu", "gpu"] {
        let o = command()
            .arg("info")
            .env("DCIRNET_PROFILE", profile)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let want = format!("kernel profile: {profile}");
        assert!(stdout(&o).lines().any(|l| l == want), "{}", stdout(&o));
    }
}
