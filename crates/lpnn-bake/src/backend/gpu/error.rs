//! Why the GPU backend cannot bake. Its own file, which imports nothing of the crate, so that
//! [`crate::backend::BakeError`] can hold it while the GPU backend implements the trait
//! defined beside that error (no circle between files).

/// Why the GPU cannot bake (each is a reason to fall back to the CPU under `--backend auto`).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GpuError {
    #[error("no Vulkan adapter{}", if *.software_only { " other than a software one (software adapters run only when one is asked for: AdapterChoice::Any)" } else { "" })]
    NoAdapter { software_only: bool },
    #[error("the adapter refused a device: {0}")]
    RequestDevice(String),
    #[error("the adapter allows {have} {what}, the kernels need {need}")]
    Limit {
        what: &'static str,
        need: u64,
        have: u64,
    },
    #[error("the scene's {what} take {bytes} bytes, more than the device's {limit}")]
    TooLarge {
        what: &'static str,
        bytes: u64,
        limit: u64,
    },
    #[error("the BVH is {depth} levels deep, more than the GPU traversal's {max}")]
    TreeTooDeep { depth: usize, max: usize },
    #[error("the BVH was built without its binary tree (SceneBvh::build_keeping_binary)")]
    NoBinaryTree,
    #[error("the device ran out of memory: {0}")]
    OutOfMemory(String),
    #[error("the device was lost: {0}")]
    DeviceLost(String),
    #[error("a dispatch took longer than {seconds}s")]
    Timeout { seconds: u64 },
    #[error("GPU error: {0}")]
    Device(String),
    #[error("this backend was prepared for another scene ({0})")]
    SceneMismatch(&'static str),
}
