//! The GPU backend: the bake as wgpu compute shaders on Vulkan.
//!
//! ```no_run
//! use lpnn_bake::backend::BakeBackend;
//! use lpnn_bake::backend::gpu::{AdapterChoice, GpuBackend, GpuDevice};
//! use lpnn_bake::trace::radiance::{RadianceSettings, Tracer};
//! use lpnn_bake::{bvh::SceneBvh, scene::import, trace::sky::Sky};
//!
//! let scene = import::load("level.glb".as_ref())?;
//! let bvh = SceneBvh::build(&scene);
//! let tracer = Tracer::new(&scene, &bvh, &Sky::None);
//! let device = GpuDevice::open(AdapterChoice::Any)?; // lavapipe counts
//! let gpu = GpuBackend::new(device, &tracer)?; // uploads the scene once
//! let sh = gpu.bake(&tracer, &[glam::Vec3::ZERO], &[0], &RadianceSettings::default(), &|_| {})?;
//! println!("{:?} on {}", sh[0].coeffs[0], gpu.name());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Kernels, one WGSL file each under `shaders/`, with `common.wgsl` (traversal, triangle test,
//! random numbers) prepended: `radiance.wgsl` (the integrator of [`crate::trace::radiance`], one
//! workgroup per probe) and `closest_hit.wgsl` (batches of rays: the classification rays, the
//! feature rays, whose occlusion is a closest hit within the ray's length, and the traversal
//! parity test), whose entry point `closest_hit_entry.wgsl` it shares with the wide-tree kernel.
//!
//! What the GPU computes is what the CPU computes, from the same random numbers: every path
//! draws from the 32-bit counter-based stream both backends share ([`lpnn_core::rng::PathRng`]:
//! PCG's hash keyed by seed, probe and path; WGSL has no 64-bit integers), emitters are picked
//! with an f32 draw against the table in f32 on both, and the probes' stratified direction
//! sets are the CPU's (rotation and spherical-Fibonacci points computed on the host). So the
//! two agree sample by sample, bounces, emitter sampling and Russian roulette included, up to
//! float rounding (relative differences of 2e-7 to 9e-7 on lavapipe; tested).
//!
//! Large bakes are split into dispatches of at most [`PATHS_PER_DISPATCH`] paths, each waited
//! for with a timeout, which keeps every submission under a desktop driver's watchdog.

pub mod cwbvh;
pub mod error;
pub mod upload;

use crate::backend::{BakeBackend, BakeError, Tick};
use crate::trace::radiance::{RadianceSettings, Tracer, probe_rotation};
use bytemuck::Pod;
use glam::Vec3;
use lpnn_core::ray::{Hit, Ray};
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::sphere::fibonacci_point;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use upload::{GpuProbe, LightArrays, RadianceParams, SceneArrays};
use wgpu::util::DeviceExt;

pub use error::GpuError;
pub use upload::MAX_DEPTH;

/// The kernels' WGSL sources, `common.wgsl` first.
pub mod shaders {
    pub const COMMON: &str = include_str!("shaders/common.wgsl");
    pub const RADIANCE: &str = include_str!("shaders/radiance.wgsl");
    /// The BVH2 traversal with the closest-hit entry point.
    pub const CLOSEST_HIT: &str = concat!(
        include_str!("shaders/closest_hit.wgsl"),
        "\n",
        include_str!("shaders/closest_hit_entry.wgsl")
    );
    /// The wide-tree traversal, measured against the BVH2 one (see [`super::cwbvh`]), with the
    /// same entry point.
    pub const CLOSEST_HIT_CWBVH: &str = concat!(
        include_str!("shaders/closest_hit_cwbvh.wgsl"),
        "\n",
        include_str!("shaders/closest_hit_entry.wgsl")
    );

    /// A kernel's full source.
    pub fn source(kernel: &str) -> String {
        format!("{COMMON}\n{kernel}")
    }
}

/// Paths per dispatch (probes × directions): a few hundred milliseconds on a data-centre GPU.
pub const PATHS_PER_DISPATCH: u64 = 1 << 21;
/// Rays per closest-hit dispatch.
const RAYS_PER_DISPATCH: usize = 1 << 20;
/// How long one dispatch may take before the bake gives up on the device.
const DISPATCH_TIMEOUT: Duration = Duration::from_secs(120);

/// Which adapters count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Hardware only (discrete, integrated or virtual GPUs): `--backend auto`. A software
    /// rasterizer such as lavapipe is slower than the CPU backend.
    Hardware,
    /// Any Vulkan adapter, software included: `--backend gpu`.
    Any,
}

/// An open device with the kernels compiled.
pub struct GpuDevice {
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    limits: wgpu::Limits,
    radiance: wgpu::ComputePipeline,
    closest_hit: wgpu::ComputePipeline,
    /// The first error the device reported since it was last checked.
    error: Arc<Mutex<Option<GpuError>>>,
}

fn compile(device: &wgpu::Device, name: &str, src: &str) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(name),
        source: wgpu::ShaderSource::Wgsl(shaders::source(src).into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(name),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    })
}

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl GpuDevice {
    /// Whether this machine may have a hardware GPU: Linux exposes one as a DRM render node
    /// (`/dev/dri/renderD*`), NVIDIA's driver as `/dev/nvidia*`, WSL as `/dev/dxg`. Where none
    /// exists `--backend auto` goes to the CPU without loading Vulkan at all. Elsewhere
    /// (not Linux) it is always true and the adapter list decides.
    pub fn hardware_present() -> bool {
        if !cfg!(target_os = "linux") {
            return true;
        }
        let any = |dir: &str, prefix: &str| {
            std::fs::read_dir(dir).is_ok_and(|d| {
                d.flatten()
                    .any(|e| e.file_name().to_string_lossy().starts_with(prefix))
            })
        };
        any("/dev/dri", "renderD") || any("/dev", "nvidia") || Path::new("/dev/dxg").exists()
    }

    /// Opens the best Vulkan adapter that `choice` allows and compiles the kernels.
    pub fn open(choice: AdapterChoice) -> Result<GpuDevice, GpuError> {
        if choice == AdapterChoice::Hardware && !Self::hardware_present() {
            return Err(GpuError::NoAdapter {
                software_only: false,
            });
        }
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        desc.flags = wgpu::InstanceFlags::empty();
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let any = !adapters.is_empty();
        adapters.retain(|a| {
            choice == AdapterChoice::Any || a.get_info().device_type != wgpu::DeviceType::Cpu
        });
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let Some(adapter) = adapters.into_iter().next() else {
            return Err(GpuError::NoAdapter { software_only: any });
        };
        let have = adapter.limits();
        let need_buffers = 13;
        if have.max_storage_buffers_per_shader_stage < need_buffers {
            return Err(GpuError::Limit {
                what: "storage buffers per shader stage",
                need: need_buffers as u64,
                have: have.max_storage_buffers_per_shader_stage as u64,
            });
        }
        let limits = wgpu::Limits {
            max_storage_buffers_per_shader_stage: need_buffers,
            max_storage_buffer_binding_size: have.max_storage_buffer_binding_size,
            max_buffer_size: have.max_buffer_size,
            ..wgpu::Limits::downlevel_defaults()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lpnn"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::RequestDevice(e.to_string()))?;
        let error: Arc<Mutex<Option<GpuError>>> = Arc::default();
        let slot = error.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let e = match e {
                wgpu::Error::OutOfMemory { .. } => GpuError::OutOfMemory(e.to_string()),
                e => GpuError::Device(e.to_string()),
            };
            slot.lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(e);
        }));
        let slot = error.clone();
        device.set_device_lost_callback(move |_, message| {
            slot.lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(GpuError::DeviceLost(message));
        });
        let radiance = compile(&device, "radiance", shaders::RADIANCE);
        let closest_hit = compile(&device, "closest_hit", shaders::CLOSEST_HIT);
        let dev = GpuDevice {
            info: adapter.get_info(),
            device,
            queue,
            limits,
            radiance,
            closest_hit,
            error,
        };
        dev.check()?;
        Ok(dev)
    }

    /// The adapter, as the layout's provenance names it: "NVIDIA H100 (Vulkan, discrete)".
    pub fn adapter(&self) -> String {
        let kind = match self.info.device_type {
            wgpu::DeviceType::DiscreteGpu => "discrete",
            wgpu::DeviceType::IntegratedGpu => "integrated",
            wgpu::DeviceType::VirtualGpu => "virtual",
            wgpu::DeviceType::Cpu => "software",
            wgpu::DeviceType::Other => "other",
        };
        format!("{} (Vulkan, {kind})", self.info.name)
    }

    /// Whether the adapter is a software one (lavapipe).
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// A kernel compiled on demand (`common.wgsl` prepended).
    fn pipeline(&self, name: &str, src: &str) -> wgpu::ComputePipeline {
        compile(&self.device, name, src)
    }

    /// Traces `rays` with a closest-hit kernel whose bindings are (params, nodes, triangles,
    /// rays, hits), in dispatches of at most [`RAYS_PER_DISPATCH`]: per ray the kernel's four
    /// words (t, u, v as bits, then the triangle or `u32::MAX` for a miss).
    fn trace_rays(
        &self,
        pipeline: &wgpu::ComputePipeline,
        nodes: &wgpu::Buffer,
        tris: &wgpu::Buffer,
        rays: &[Ray],
    ) -> Result<Vec<[u32; 4]>, GpuError> {
        let mut out = Vec::with_capacity(rays.len());
        for chunk in rays.chunks(RAYS_PER_DISPATCH) {
            let data: Vec<[f32; 4]> = chunk
                .iter()
                .flat_map(|r| {
                    [
                        [r.origin.x, r.origin.y, r.origin.z, r.t_max.min(f32::MAX)],
                        [r.dir.x, r.dir.y, r.dir.z, 0.0],
                    ]
                })
                .collect();
            let params = self
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("hit params"),
                    contents: bytemuck::cast_slice(&[chunk.len() as u32, 0, 0, 0]),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
            let ray_buf = self.storage("rays", &data)?;
            let hits = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("hits"),
                size: (chunk.len() * 16) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let bytes = self.run(
                pipeline,
                &[&params, nodes, tris, &ray_buf, &hits],
                chunk.len().div_ceil(64) as u32,
                &hits,
            )?;
            out.extend_from_slice(bytemuck::cast_slice::<u8, [u32; 4]>(&bytes));
        }
        Ok(out)
    }

    /// The first error reported since the last check.
    fn check(&self) -> Result<(), GpuError> {
        match self.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn storage<T: Pod>(&self, what: &'static str, data: &[T]) -> Result<wgpu::Buffer, GpuError> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let limit = self.limits.max_storage_buffer_binding_size;
        if bytes.len() as u64 > limit {
            return Err(GpuError::TooLarge {
                what,
                bytes: bytes.len() as u64,
                limit,
            });
        }
        // Bindings may not be empty: an unused array holds one zeroed element.
        let padded;
        let contents = if bytes.is_empty() {
            padded = vec![0u8; size_of::<T>().max(16)];
            &padded[..]
        } else {
            bytes
        };
        Ok(self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(what),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            }))
    }

    /// Runs `groups` workgroups of `pipeline` over `buffers` (binding i = buffers[i]) and reads
    /// back `output` (bytes) from the last one.
    fn run(
        &self,
        pipeline: &wgpu::ComputePipeline,
        buffers: &[&wgpu::Buffer],
        groups: u32,
        output: &wgpu::Buffer,
    ) -> Result<Vec<u8>, GpuError> {
        let layout = pipeline.get_bind_group_layout(0);
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &layout,
            entries: &entries,
        });
        let size = output.size();
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            // Two dimensions past the per-dimension limit; kernels skip the overhang.
            let x = groups.min(65_535);
            pass.dispatch_workgroups(x, groups.div_ceil(x.max(1)), 1);
        }
        enc.copy_buffer_to_buffer(output, 0, &staging, 0, size);
        let submission = self.queue.submit([enc.finish()]);
        // A refused submission reports its reason here, before the wait would.
        self.check()?;
        let mapped: Arc<Mutex<Option<Result<(), wgpu::BufferAsyncError>>>> = Arc::default();
        let done = mapped.clone();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            *done.lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
        });
        match self.device.poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: Some(DISPATCH_TIMEOUT),
        }) {
            Ok(_) => {}
            Err(wgpu::PollError::Timeout) => {
                return Err(GpuError::Timeout {
                    seconds: DISPATCH_TIMEOUT.as_secs(),
                });
            }
            Err(e) => return Err(GpuError::Device(e.to_string())),
        }
        self.check()?;
        match mapped.lock().unwrap_or_else(|p| p.into_inner()).take() {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(GpuError::Device(e.to_string())),
            None => return Err(GpuError::Device("the readback was never mapped".into())),
        }
        let data = staging
            .slice(..)
            .get_mapped_range()
            .map_err(|e| GpuError::Device(e.to_string()))?
            .to_vec();
        staging.unmap();
        Ok(data)
    }
}

/// The scene's buffers on the device.
struct Uploaded {
    nodes: wgpu::Buffer,
    tris: wgpu::Buffer,
    tri_uv: wgpu::Buffer,
    tri_material: wgpu::Buffer,
    textures: wgpu::Buffer,
    base: RadianceParams,
    /// What the scene was, to refuse another one.
    triangles: usize,
}

/// A lighting's buffers on the device, and the arrays they hold (a bake whose tracer lights
/// the scene otherwise, another scenario, uploads its own in their place).
struct UploadedLight {
    /// [`Tracer::lighting`] of the tracer it was made from.
    id: u64,
    /// The kernel's parameters that say what the buffers hold (counts, sky kind and size).
    params: RadianceParams,
    materials: wgpu::Buffer,
    lights: wgpu::Buffer,
    emitters: wgpu::Buffer,
    area_pdf: wgpu::Buffer,
    sky: wgpu::Buffer,
}

impl UploadedLight {
    /// Uploads `a` (of the tracer whose [`Tracer::lighting`] is `id`); `base` is the scene's
    /// parameters, which it completes.
    fn new(
        d: &GpuDevice,
        id: u64,
        a: &LightArrays,
        base: RadianceParams,
    ) -> Result<UploadedLight, GpuError> {
        Ok(UploadedLight {
            id,
            params: RadianceParams {
                lights: a.lights.len() as u32,
                emitters: a.emitters.len() as u32,
                sky_kind: a.sky_kind,
                sky_constant: a.sky_constant,
                sky_size: a.sky_size,
                ..base
            },
            materials: d.storage("materials", &a.materials)?,
            lights: d.storage("lights", &a.lights)?,
            emitters: d.storage("emitters", &a.emitters)?,
            area_pdf: d.storage("emitter densities", &a.area_pdf)?,
            sky: d.storage("sky", &a.sky)?,
        })
    }
}

/// The GPU backend for one scene: its geometry, BVH, materials, textures, lights, emitters and
/// sky uploaded once ([`GpuBackend::new`], the fallible prepare step), then baked as often as
/// the job needs (candidates, evaluation points, their rebake).
pub struct GpuBackend {
    device: GpuDevice,
    scene: Uploaded,
    /// The lighting last baked (the scene's own until a scenario's replaces it).
    light: std::sync::Mutex<std::sync::Arc<UploadedLight>>,
}

impl GpuBackend {
    /// Uploads `tracer`'s scene to `device`.
    pub fn new(device: GpuDevice, tracer: &Tracer) -> Result<GpuBackend, GpuError> {
        let a = SceneArrays::new(tracer)?;
        let d = &device;
        let scene = Uploaded {
            nodes: d.storage("BVH nodes", &a.nodes)?,
            tris: d.storage("triangles", &a.tris)?,
            tri_uv: d.storage("texture coordinates", &a.tri_uv)?,
            tri_material: d.storage("triangle materials", &a.tri_material)?,
            textures: d.storage("textures", &a.textures)?,
            base: RadianceParams {
                eps: a.eps,
                textures: (a.textures.len() > 256) as u32,
                ..RadianceParams::default()
            },
            triangles: a.tris.len(),
        };
        let light = UploadedLight::new(d, tracer.lighting(), &a.lighting, scene.base)?;
        device.check()?;
        Ok(GpuBackend {
            device,
            scene,
            light: std::sync::Mutex::new(std::sync::Arc::new(light)),
        })
    }

    /// The buffers of the lighting `tracer` traces: those uploaded last when it is the same
    /// ([`Tracer::lighting`]), else its own, uploaded now (a scenario's lights, emission and
    /// sky; the geometry stays).
    fn lighting(&self, tracer: &Tracer) -> Result<std::sync::Arc<UploadedLight>, GpuError> {
        let mut held = self.light.lock().unwrap_or_else(|p| p.into_inner());
        if held.id != tracer.lighting() {
            let arrays = LightArrays::new(tracer);
            let light =
                UploadedLight::new(&self.device, tracer.lighting(), &arrays, self.scene.base)?;
            *held = std::sync::Arc::new(light);
        }
        Ok(held.clone())
    }

    /// The adapter this backend runs on.
    pub fn adapter(&self) -> String {
        self.device.adapter()
    }

    /// Whether it runs on a software adapter.
    pub fn is_software(&self) -> bool {
        self.device.is_software()
    }

    fn same_scene(&self, tracer: &Tracer) -> Result<(), GpuError> {
        if tracer.scene.triangle_count() != self.scene.triangles {
            return Err(GpuError::SceneMismatch("triangle count"));
        }
        Ok(())
    }

    /// The closest hit of every ray, as [`lpnn_core::ray::RayQuery::closest_hits`] on the CPU.
    pub fn trace_closest(
        &self,
        tracer: &Tracer,
        rays: &[Ray],
    ) -> Result<Vec<Option<Hit>>, GpuError> {
        self.same_scene(tracer)?;
        let words = self.device.trace_rays(
            &self.device.closest_hit,
            &self.scene.nodes,
            &self.scene.tris,
            rays,
        )?;
        let mut out = Vec::with_capacity(rays.len());
        for (w, r) in words.iter().zip(rays) {
            if w[3] == u32::MAX {
                out.push(None);
                continue;
            }
            let triangle = w[3];
            let p = tracer.scene.positions[triangle as usize];
            let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            out.push(Some(Hit {
                t: f32::from_bits(w[0]),
                triangle,
                u: f32::from_bits(w[1]),
                v: f32::from_bits(w[2]),
                normal,
                // By winding, as the CPU decides it.
                front_face: normal.dot(r.dir) < 0.0,
            }));
        }
        Ok(out)
    }

    fn bake_sh(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        tick: Tick,
    ) -> Result<Vec<Sh9Rgb>, GpuError> {
        self.same_scene(tracer)?;
        let light = self.lighting(tracer)?;
        let n = settings.samples.max(1) as usize;
        let fib: Vec<[f32; 4]> = (0..n)
            .map(|i| {
                let f = fibonacci_point(i, n);
                [f.x, f.y, f.z, 0.0]
            })
            .collect();
        let d = &self.device;
        let fib = d.storage("directions", &fib)?;
        let per_dispatch = ((PATHS_PER_DISPATCH / n as u64).max(1) as usize).min(1 << 16);
        let mut out = Vec::with_capacity(points.len());
        for (points, ids) in points
            .chunks(per_dispatch)
            .zip(stream_ids.chunks(per_dispatch))
        {
            let probes: Vec<GpuProbe> = points
                .iter()
                .zip(ids)
                .map(|(p, id)| {
                    // The CPU's rotation from the probe's own stream: the same direction set.
                    let rot = probe_rotation(settings.seed, *id);
                    let m = glam::Mat3::from_quat(rot).transpose();
                    GpuProbe {
                        position: (*p).into(),
                        stream_lo: *id as u32,
                        row0: [
                            m.x_axis.x,
                            m.x_axis.y,
                            m.x_axis.z,
                            f32::from_bits((*id >> 32) as u32),
                        ],
                        row1: m.y_axis.extend(0.0).into(),
                        row2: m.z_axis.extend(0.0).into(),
                    }
                })
                .collect();
            let params = RadianceParams {
                probes: points.len() as u32,
                samples: n as u32,
                bounces: settings.bounces,
                seed: [settings.seed as u32, (settings.seed >> 32) as u32],
                ..light.params
            };
            let params = d
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("radiance params"),
                    contents: bytemuck::bytes_of(&params),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
            let probe_buf = d.storage("probes", &probes)?;
            let sh = d.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sh"),
                size: (points.len() * 27 * 4) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let s = &self.scene;
            let bytes = d.run(
                &d.radiance,
                &[
                    &params,
                    &s.nodes,
                    &s.tris,
                    &s.tri_uv,
                    &s.tri_material,
                    &light.materials,
                    &s.textures,
                    &light.lights,
                    &light.emitters,
                    &light.area_pdf,
                    &light.sky,
                    &probe_buf,
                    &fib,
                    &sh,
                ],
                points.len() as u32,
                &sh,
            )?;
            let floats: &[f32] = bytemuck::cast_slice(&bytes);
            for c in floats.chunks_exact(27) {
                let mut sh = Sh9Rgb::ZERO;
                for (k, coeff) in sh.coeffs.iter_mut().enumerate() {
                    *coeff = [c[3 * k], c[3 * k + 1], c[3 * k + 2]];
                }
                out.push(sh);
            }
            tick(points.len() as u64);
        }
        Ok(out)
    }
}

impl BakeBackend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {}", self.adapter())
    }

    fn bake(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        tick: Tick,
    ) -> Result<Vec<Sh9Rgb>, BakeError> {
        assert_eq!(points.len(), stream_ids.len(), "one stream id per point");
        Ok(self.bake_sh(tracer, points, stream_ids, settings, tick)?)
    }

    fn closest_hits(&self, tracer: &Tracer, rays: &[Ray]) -> Result<Vec<Option<Hit>>, BakeError> {
        Ok(self.trace_closest(tracer, rays)?)
    }

    /// Every candidate's rays in one batch of closest hits (the kernel has no any-hit exit: a
    /// hit within the ray's length occludes).
    fn feature_hits(
        &self,
        tracer: &Tracer,
        rays: &[lpnn_core::features::FeatureRays],
    ) -> Result<Vec<lpnn_core::features::FeatureHits>, BakeError> {
        let all: Vec<Ray> = rays
            .iter()
            .flat_map(|r| r.normal.iter().chain(&r.occlusion).copied())
            .collect();
        let hits = self.trace_closest(tracer, &all)?;
        let mut at = 0;
        Ok(rays
            .iter()
            .map(|r| {
                let (n, o) = (r.normal.len(), r.occlusion.len());
                let normal = hits[at..at + n].to_vec();
                let occluded = hits[at + n..at + n + o]
                    .iter()
                    .map(Option::is_some)
                    .collect();
                at += n + o;
                lpnn_core::features::FeatureHits { normal, occluded }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every kernel parses and validates with naga, with no device needed.
    #[test]
    fn shaders_validate() {
        for (name, src) in [
            ("radiance", shaders::RADIANCE),
            ("closest_hit", shaders::CLOSEST_HIT),
            ("closest_hit_cwbvh", shaders::CLOSEST_HIT_CWBVH),
        ] {
            let full = shaders::source(src);
            let module = naga::front::wgsl::parse_str(&full)
                .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(&full)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::empty(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}.wgsl does not validate: {e:?}"));
        }
    }

    /// The host structs have the WGSL structs' sizes, as naga lays them out.
    #[test]
    fn host_structs_match_wgsl_layout() {
        let module = naga::front::wgsl::parse_str(&shaders::source(shaders::RADIANCE)).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let size = |name: &str| {
            let (h, _) = module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("no struct {name}"));
            layouter[h].size as usize
        };
        assert_eq!(size("Node"), size_of::<upload::GpuNode>());
        assert_eq!(size("Tri"), size_of::<upload::GpuTri>());
        assert_eq!(size("Material"), size_of::<upload::GpuMaterial>());
        assert_eq!(size("Light"), size_of::<upload::GpuLight>());
        assert_eq!(size("Probe"), size_of::<GpuProbe>());
        assert_eq!(size("Params"), size_of::<RadianceParams>());
    }
}
