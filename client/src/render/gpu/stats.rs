//! Frame statistics and the read-back of GPU counters: the draw-state buffer is copied into a
//! mappable buffer each frame while no earlier copy is still being mapped, so the viewer reads
//! its counters a frame or two late without stalling, and headless code can block on them.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

use bytemuck::Pod;
use cas_shaders::types::DrawState;
use wgpu::{Buffer, BufferUsages, Device, Queue};

use crate::render::RenderError;

/// What one frame drew and uploaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Nodes in the store, and its slot count (the compute pass covers every slot).
    pub nodes: u64,
    pub slots: u64,
    /// Nodes that passed culling (GPU counter).
    pub visible_nodes: Option<u64>,
    /// Points asked for by the visible nodes.
    pub generated_points: Option<u64>,
    /// Points drawn (GPU path: clamped to the point buffer).
    pub drawn_points: Option<u64>,
    /// Node record bytes uploaded this frame (the delta since the previous frame).
    pub uploaded_node_bytes: u64,
    /// Point bytes uploaded this frame (CPU generation only).
    pub uploaded_point_bytes: u64,
    /// The point buffer was too small; it has been grown for the next frame.
    pub overflowed: bool,
}

const IDLE: u8 = 0;
const COPIED: u8 = 1;
const MAPPING: u8 = 2;
const READY: u8 = 3;
const FAILED: u8 = 4;

pub struct StatsReadback {
    buffer: Buffer,
    phase: Arc<AtomicU8>,
}

impl StatsReadback {
    pub fn new(device: &Device) -> Self {
        StatsReadback {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cas draw state readback"),
                size: std::mem::size_of::<DrawState>() as u64,
                usage: BufferUsages::MAP_READ | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            phase: Arc::new(AtomicU8::new(IDLE)),
        }
    }

    pub fn encode_copy(&self, encoder: &mut wgpu::CommandEncoder, state: &Buffer) {
        if self
            .phase
            .compare_exchange(IDLE, COPIED, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            encoder.copy_buffer_to_buffer(state, 0, &self.buffer, 0, self.buffer.size());
        }
    }

    pub fn start_map(&self) {
        if self
            .phase
            .compare_exchange(COPIED, MAPPING, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            let phase = self.phase.clone();
            self.buffer.map_async(wgpu::MapMode::Read, .., move |r| {
                phase.store(if r.is_ok() { READY } else { FAILED }, Ordering::Release);
            });
        }
    }

    pub fn poll(&self, device: &Device, blocking: bool) -> Result<Option<DrawState>, RenderError> {
        let phase = self.phase.load(Ordering::Acquire);
        if phase != MAPPING && phase != READY && phase != FAILED {
            return Ok(None);
        }
        let poll = if blocking {
            wgpu::PollType::wait_indefinitely()
        } else {
            wgpu::PollType::Poll
        };
        device
            .poll(poll)
            .map_err(|e| RenderError::Gpu(e.to_string()))?;
        match self.phase.load(Ordering::Acquire) {
            READY => {
                let state = {
                    let view = self
                        .buffer
                        .get_mapped_range(..)
                        .map_err(|e| RenderError::Gpu(e.to_string()))?;
                    bytemuck::pod_read_unaligned::<DrawState>(&view)
                };
                self.buffer.unmap();
                self.phase.store(IDLE, Ordering::Release);
                Ok(Some(state))
            }
            FAILED => {
                self.phase.store(IDLE, Ordering::Release);
                Err(RenderError::Gpu("mapping the draw state failed".into()))
            }
            _ => Ok(None),
        }
    }
}

/// Copies `bytes` of `source` into a fresh mappable buffer and reads it (blocking).
pub fn read_buffer<T: Pod>(
    device: &Device,
    queue: &Queue,
    source: &Buffer,
    bytes: u64,
) -> Result<Vec<T>, RenderError> {
    let size = std::mem::size_of::<T>() as u64;
    let bytes = (bytes / size * size).min(source.size());
    if bytes == 0 {
        return Ok(Vec::new());
    }
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("cas readback"),
        size: bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
        usage: BufferUsages::MAP_READ | BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(source, 0, &readback, 0, readback.size());
    queue.submit([encoder.finish()]);
    map_blocking(device, &readback)?;
    let out = {
        let view = readback
            .get_mapped_range(..)
            .map_err(|e| RenderError::Gpu(e.to_string()))?;
        view[..bytes as usize]
            .chunks_exact(size as usize)
            .map(bytemuck::pod_read_unaligned)
            .collect()
    };
    readback.unmap();
    Ok(out)
}

/// Maps a whole buffer for reading and waits for it.
pub fn map_blocking(device: &Device, buffer: &Buffer) -> Result<(), RenderError> {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| RenderError::Gpu(e.to_string()))?;
    match rx.recv() {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(RenderError::Gpu(e.to_string())),
        Err(_) => Err(RenderError::Gpu("map callback dropped".into())),
    }
}
