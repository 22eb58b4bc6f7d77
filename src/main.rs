//! The `dcirnet` command line.

use clap::{Parser, Subcommand};
use dcirnet::{context, GpuContext};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dcirnet",
    version,
    about = "DCIRNet depth completion on any GPU (wgpu)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Lists the adapters, the chosen one, its kernel profile, features and limits.
    Info,
}

fn info() -> dcirnet::Result<()> {
    let opts = dcirnet::ContextOptions::from_env()?;
    println!("adapters:");
    for a in context::enumerate_adapters(opts.backends) {
        println!(
            "  {} ({:?}, {:?}, driver {} {})",
            a.name, a.backend, a.device_type, a.driver, a.driver_info
        );
    }
    let ctx = GpuContext::with_options(&opts)?;
    println!("chosen: {}", ctx.adapter_summary());
    println!("kernel profile: {}", ctx.profile());
    println!("features: {:?}", ctx.device().features());
    let l = ctx.device().limits();
    println!("limits:");
    println!(
        "  max_storage_buffer_binding_size: {}",
        l.max_storage_buffer_binding_size
    );
    println!("  max_buffer_size: {}", l.max_buffer_size);
    println!(
        "  max_compute_workgroup_storage_size: {}",
        l.max_compute_workgroup_storage_size
    );
    println!(
        "  max_compute_invocations_per_workgroup: {}",
        l.max_compute_invocations_per_workgroup
    );
    println!(
        "  max_compute_workgroups_per_dimension: {}",
        l.max_compute_workgroups_per_dimension
    );
    println!(
        "  max_storage_buffers_per_shader_stage: {}",
        l.max_storage_buffers_per_shader_stage
    );
    println!(
        "  min_storage_buffer_offset_alignment: {}",
        l.min_storage_buffer_offset_alignment
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info => info(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dcirnet: {e}");
            ExitCode::from(2)
        }
    }
}
