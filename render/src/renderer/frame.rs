//! One frame: the ground shadow pass, then per camera its uniform, the culled scene
//! pass (spears, leaves, soil chunks, walls) and the copies into its readback
//! buffers, all in one submission, then the read back.

use glam::Affine3A;

use super::bed_upload::SceneGpu;
use super::culling::{SPEAR_REACH_M, index_range, visible_x_range};
use super::shadows::{ShadowSetup, shadow_passes};
use super::targets::{Targets, copy_to_readback};
use super::uniforms::light_patches;
use super::{CameraImage, Outputs, RenderTiming, Renderer};
use crate::camera::Intrinsics;
use crate::error::RenderError;
use crate::lighting::{LightingMode, LightingParams};

/// What every camera of one frame shares.
struct FrameSetup<'a> {
    world_from_rig: Affine3A,
    intr: Intrinsics,
    lighting: &'a LightingParams,
    outputs: Outputs,
    frame_seed: u64,
    /// The enclosure is drawn (cover on).
    walls_on: bool,
    /// Brightness of the background sky, 0..1.
    sky_level: f64,
    shadow: ShadowSetup,
}

impl Renderer {
    /// Renders every camera of the rig at `world_from_rig`. `rig_from_cameras` gives
    /// each camera's pose on the rig (OpenCV axes); `frame_seed` seeds the sensor noise.
    ///
    /// # Errors
    /// No bed loaded, more cameras than targets, GPU errors or a failed readback.
    pub fn render(
        &mut self,
        world_from_rig: Affine3A,
        rig_from_cameras: &[Affine3A],
        names: &[String],
        lighting: &LightingParams,
        outputs: Outputs,
        frame_seed: u64,
    ) -> Result<Vec<CameraImage>, RenderError> {
        let t_start = std::time::Instant::now();
        let Some(scene) = &self.scene else { return Err(RenderError::Gpu("no bed loaded".into())) };
        if rig_from_cameras.len() > self.targets.len() {
            return Err(RenderError::Gpu(format!("{} cameras but {} render targets", rig_from_cameras.len(), self.targets.len())));
        }
        lighting.validate()?;
        let intr = self.params.intrinsics();
        let walls_on = lighting.mode == LightingMode::Enclosure;
        // The background where no geometry is hit: the sky, as bright as the scene's sky
        // (nominal at sky_intensity >= 1, black at night).
        let sky_level = if walls_on { 1.0 } else { f64::from(lighting.sky_intensity.clamp(0.0, 1.0)) };
        let device = &self.gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        // The ground shadow map first: shared by the three cameras.
        let shadow = shadow_passes(&light_patches(&scene.enclosure, world_from_rig, lighting), world_from_rig, lighting);
        self.encode_shadows(&mut encoder, world_from_rig, &shadow);
        let frame = FrameSetup { world_from_rig, intr, lighting, outputs, frame_seed, walls_on, sky_level, shadow };
        let mut poses = Vec::with_capacity(rig_from_cameras.len());
        for (ci, rig_from_camera) in rig_from_cameras.iter().enumerate() {
            let world_from_camera = world_from_rig * *rig_from_camera;
            poses.push(world_from_camera);
            self.encode_camera(&mut encoder, scene, &frame, ci, world_from_camera)?;
        }
        let passes = 1 + rig_from_cameras.len() as u32;
        if let Some(timer) = &self.pass_timer {
            timer.resolve(&mut encoder, passes);
        }
        self.gpu.queue.submit(Some(encoder.finish()));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        let (t_submit, t_done) = self.wait_for_readback(rig_from_cameras.len(), outputs)?;
        let (images, distortion_ms) = self.read_images(&poses, names, intr, outputs)?;
        let readback_ms = t_done.elapsed().as_secs_f64() * 1e3;
        let pass_ms = match &self.pass_timer {
            Some(timer) => timer.read(device, passes)?,
            None => Vec::new(),
        };
        self.last_timing = RenderTiming {
            encode_ms: (t_submit - t_start).as_secs_f64() * 1e3,
            gpu_ms: (t_done - t_submit).as_secs_f64() * 1e3,
            readback_ms,
            distortion_ms,
            shadow_pass_ms: pass_ms.first().copied(),
            camera_pass_ms: pass_ms.get(1..).map(<[f64]>::to_vec).unwrap_or_default(),
        };
        Ok(images)
    }

    /// Records camera `ci`: its uniform, the scene pass over what it can see, and the
    /// copies of the wanted targets into its readback buffers.
    fn encode_camera(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneGpu,
        frame: &FrameSetup,
        ci: usize,
        world_from_camera: Affine3A,
    ) -> Result<(), RenderError> {
        let (w, h) = (self.params.width, self.params.height);
        let uniform = self.frame_uniform(
            scene,
            frame.world_from_rig,
            world_from_camera,
            &frame.intr,
            frame.lighting,
            frame.frame_seed,
            ci,
            &frame.shadow,
        );
        let t = &self.targets[ci];
        self.gpu.queue.write_buffer(&t.uniform, 0, bytemuck::bytes_of(&uniform));
        let x_range = visible_x_range(frame.world_from_rig, world_from_camera, &frame.intr, w, h, &scene.enclosure, frame.walls_on);
        self.draw_scene(encoder, scene, t, frame, ci, x_range)?;
        copy_to_readback(encoder, &t.colour, &t.readback[0], self.padded_row, (w, h));
        if frame.outputs.depth {
            copy_to_readback(encoder, &t.depth_bits, &t.readback[1], self.padded_row, (w, h));
        }
        if frame.outputs.id {
            copy_to_readback(encoder, &t.id, &t.readback[2], self.padded_row, (w, h));
        }
        Ok(())
    }

    /// The scene pass of camera `ci` into `t`: spears, leaves and soil chunks within `(x_lo, x_hi)`,
    /// and the enclosure's walls when the cover is on.
    fn draw_scene(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        scene: &SceneGpu,
        t: &Targets,
        frame: &FrameSetup,
        ci: usize,
        (x_lo, x_hi): (f32, f32),
    ) -> Result<(), RenderError> {
        let full = frame.outputs.depth || frame.outputs.id;
        let vi = usize::from(full);
        let sky_level = frame.sky_level;
        let clear_u = wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store };
        let attach = |view| Some(wgpu::RenderPassColorAttachment { view, depth_slice: None, resolve_target: None, ops: clear_u });
        let colour_att = Some(wgpu::RenderPassColorAttachment {
            view: &t.colour_view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color { r: 0.35 * sky_level, g: 0.45 * sky_level, b: 0.6 * sky_level, a: 1.0 }),
                store: wgpu::StoreOp::Store,
            },
        });
        let atts_full = [colour_att.clone(), attach(&t.depth_bits_view), attach(&t.id_view)];
        let atts_rgb = [colour_att];
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            timestamp_writes: self.pass_timer.as_ref().and_then(|p| p.writes(1 + ci as u32)),
            color_attachments: if full { &atts_full } else { &atts_rgb },
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &t.zbuf_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        let Some(bg) = &t.bind_group else { return Err(RenderError::Gpu("bind group missing".into())) };
        pass.set_bind_group(0, bg, &[]);
        // Front to back: spears and leaves occlude soil, so draw them first
        // and let the depth test reject the hidden soil fragments early.
        if let Some(ib) = &self.spear_ib {
            let (a, b) = index_range(&self.spear_x, x_lo - SPEAR_REACH_M, x_hi + SPEAR_REACH_M);
            if b > a {
                pass.set_pipeline(&self.pipelines.spear[vi]);
                pass.set_vertex_buffer(0, self.spear_tpl.0.slice(..));
                pass.set_vertex_buffer(1, ib.slice(..));
                pass.set_index_buffer(self.spear_tpl.1.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..self.spear_tpl.2, 0, a..b);
            }
        }
        if let Some(ib) = &scene.leaf_ib {
            let (a, b) = index_range(&scene.leaf_x, x_lo - 0.2, x_hi + 0.2);
            if b > a {
                pass.set_pipeline(&self.pipelines.leaf[vi]);
                pass.set_vertex_buffer(0, self.leaf_tpl.0.slice(..));
                pass.set_vertex_buffer(1, ib.slice(..));
                pass.set_index_buffer(self.leaf_tpl.1.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..self.leaf_tpl.2, 0, a..b);
            }
        }
        pass.set_pipeline(&self.pipelines.soil[vi]);
        pass.set_vertex_buffer(0, scene.soil_vb.slice(..));
        pass.set_index_buffer(scene.soil_ib.slice(..), wgpu::IndexFormat::Uint32);
        for &(c0, c1, first, count) in &scene.soil_chunks {
            if c1 >= x_lo && c0 <= x_hi {
                pass.draw_indexed(first..first + count, 0, 0..1);
            }
        }
        if frame.walls_on {
            pass.set_pipeline(&self.pipelines.wall[vi]);
            pass.set_vertex_buffer(0, scene.wall_vb.slice(..));
            pass.draw(0..scene.wall_count, 0..1);
        }
        Ok(())
    }
}
