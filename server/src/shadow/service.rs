//! Shadows for the streaming server: per model, the occluder tree (built on the first light
//! anyone asks for) and a small cache of computations, one per light, shared by every session
//! that asks for the same light. A computation runs on its own thread (the work itself on
//! rayon) over every node of the model in breadth-first order, in waves that grow 4× each:
//! coarse nodes are done first, so a session can answer at once with a node's nearest computed
//! ancestor and refine as the waves complete.

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use cas_protocol::msg::{LightRequest, LightSource, ShadowKind, visibility_byte};
use glam::Vec3;
use tokio::sync::watch;

use super::{Light, OccluderTree, ShadowError, ShadowMode, ShadowParams, compute};
use crate::cut::ServedModel;

/// Lights whose results one model keeps (1 byte per node each).
pub const MAX_LIGHTS_PER_MODEL: usize = 8;
/// Nodes in the first wave; each next wave is 4× larger.
const FIRST_WAVE: usize = 1024;

/// Why a light cannot be served.
#[derive(Debug, thiserror::Error)]
pub enum LightError {
    #[error(transparent)]
    Shadow(#[from] ShadowError),
    #[error("all {MAX_LIGHTS_PER_MODEL} shadow computations of this model are in use")]
    Busy,
}

/// The cache key: the light's exact bits and the kind of shadow.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct JobKey {
    bits: [u32; 5],
    soft: bool,
}

impl JobKey {
    fn of(request: &LightRequest) -> Self {
        let bits = match request.source {
            LightSource::Point { position, radius } => [
                0,
                position[0].to_bits(),
                position[1].to_bits(),
                position[2].to_bits(),
                radius.to_bits(),
            ],
            LightSource::Directional {
                toward,
                angular_radius_rad,
            } => [
                1,
                toward[0].to_bits(),
                toward[1].to_bits(),
                toward[2].to_bits(),
                angular_radius_rad.to_bits(),
            ],
        };
        Self {
            bits,
            soft: request.shadows == ShadowKind::Soft,
        }
    }
}

/// The server's light and shadow mode for a request, checked.
pub fn light_of(request: &LightRequest) -> Result<(Light, ShadowMode), ShadowError> {
    let light = match request.source {
        LightSource::Point { position, radius } => Light::Point {
            position: Vec3::from(position),
            radius_m: radius,
        },
        LightSource::Directional {
            toward,
            angular_radius_rad,
        } => Light::Directional {
            toward: Vec3::from(toward),
            angular_radius_rad,
        },
    }
    .validated()?;
    let mode = match request.shadows {
        ShadowKind::Hard => ShadowMode::Hard,
        ShadowKind::Soft if light.is_area() => ShadowMode::Soft,
        ShadowKind::Soft => return Err(ShadowError::PointLightSoft),
    };
    Ok((light, mode))
}

/// One light's visibility of every node, filled wave by wave.
pub struct ShadowJob {
    /// For the parents a not-yet-computed node falls back on.
    model: Arc<ServedModel>,
    values: Vec<AtomicU8>,
    progress: watch::Sender<usize>,
    cancel: AtomicBool,
    /// Sessions holding a [`JobLease`]: an unfinished computation nobody holds any more (the
    /// light was dragged on) is cancelled.
    holders: AtomicUsize,
}

/// A session's hold on a computation; see [`ShadowJob::holders`].
pub struct JobLease(Arc<ShadowJob>);

impl JobLease {
    fn new(job: &Arc<ShadowJob>) -> Self {
        job.holders.fetch_add(1, Ordering::Relaxed);
        Self(Arc::clone(job))
    }
}

impl std::ops::Deref for JobLease {
    type Target = ShadowJob;
    fn deref(&self) -> &ShadowJob {
        &self.0
    }
}

impl Drop for JobLease {
    fn drop(&mut self) {
        if self.0.holders.fetch_sub(1, Ordering::Relaxed) == 1 && !self.0.is_complete() {
            self.0.cancel.store(true, Ordering::Relaxed);
        }
    }
}

impl ShadowJob {
    /// Notified with the count of nodes done (a breadth-first prefix) after every wave.
    pub fn subscribe(&self) -> watch::Receiver<usize> {
        self.progress.subscribe()
    }

    pub fn done(&self) -> usize {
        *self.progress.borrow()
    }

    pub fn is_complete(&self) -> bool {
        self.done() >= self.values.len()
    }

    /// The value of node `index`, and whether it is its own: a node not yet computed gets
    /// its nearest computed ancestor's (the root is in the first wave).
    pub fn value(&self, index: u32) -> (u8, bool) {
        let done = self.done();
        let mut node = index;
        loop {
            if (node as usize) < done {
                let v = self.values[node as usize].load(Ordering::Relaxed);
                return (v, node == index);
            }
            match self.model.parent(node) {
                Some(parent) => node = parent,
                None => return (u8::MAX, false),
            }
        }
    }

    /// Builds the model's occluder tree if no computation has yet (decoding every node, so
    /// on this thread and not a session's), then fills the values wave by wave.
    fn run(&self, tree: &TreeCell, light: Light, mode: ShadowMode) {
        let built = tree.get_or_init(|| {
            OccluderTree::from_served(&self.model)
                .map(Arc::new)
                .map_err(|e| e.to_string())
        });
        let tree = match built {
            Ok(tree) => Arc::clone(tree),
            Err(e) => {
                tracing::warn!(model = self.model.name(), "no shadows: {e}");
                self.cancel.store(true, Ordering::Relaxed);
                return;
            }
        };
        let n = self.values.len().min(tree.len());
        let params = ShadowParams::default();
        let (mut start, mut size) = (0usize, FIRST_WAVE);
        while start < n {
            let end = (start + size).min(n);
            let nodes: Vec<u32> = (start as u32..end as u32).collect();
            match compute(&tree, &light, &params, mode, &nodes, &self.cancel) {
                Ok(map) => {
                    for (&node, &v) in map.nodes.iter().zip(&map.visibility) {
                        self.values[node as usize].store(visibility_byte(v), Ordering::Relaxed);
                    }
                }
                Err(ShadowError::Cancelled) => return,
                Err(e) => {
                    // Validated before the job started; nothing else can fail here.
                    tracing::warn!("shadow computation stopped: {e}");
                    return;
                }
            }
            self.progress.send_replace(end);
            start = end;
            size *= 4;
        }
    }
}

/// The model's occluder tree, built once by the first computation that needs it.
type TreeCell = OnceLock<Result<Arc<OccluderTree>, String>>;

/// The shadows of one served model.
pub struct ModelShadows {
    model: Arc<ServedModel>,
    tree: Arc<TreeCell>,
    jobs: Mutex<Vec<(JobKey, Arc<ShadowJob>)>>,
}

impl ModelShadows {
    pub fn new(model: Arc<ServedModel>) -> Self {
        Self {
            model,
            tree: Arc::new(OnceLock::new()),
            jobs: Mutex::new(Vec::new()),
        }
    }

    /// The computation for `request`: the cached one, or a new one started on its own thread.
    pub fn job(&self, request: &LightRequest) -> Result<JobLease, LightError> {
        let (light, mode) = light_of(request)?;
        if self.model.codec().kind != cas_protocol::quant::ModelKind::Statistical {
            return Err(ShadowError::NotStatistical.into());
        }
        if let Some(Err(e)) = self.tree.get() {
            return Err(ShadowError::Model(e.clone()).into());
        }
        let key = JobKey::of(request);
        let mut jobs = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        // A computation cancelled unfinished is of no use to anyone: start it again.
        jobs.retain(|(_, j)| !j.cancel.load(Ordering::Relaxed));
        if let Some(pos) = jobs.iter().position(|(k, _)| *k == key) {
            let entry = jobs.remove(pos);
            let lease = JobLease::new(&entry.1);
            jobs.push(entry);
            return Ok(lease);
        }
        if jobs.len() >= MAX_LIGHTS_PER_MODEL {
            // Evict the least recently asked-for light no session holds any more.
            let Some(pos) = jobs
                .iter()
                .position(|(_, j)| j.holders.load(Ordering::Relaxed) == 0)
            else {
                return Err(LightError::Busy);
            };
            let (_, old) = jobs.remove(pos);
            old.cancel.store(true, Ordering::Relaxed);
        }
        let (progress, _) = watch::channel(0usize);
        let job = Arc::new(ShadowJob {
            values: (0..self.model.node_count())
                .map(|_| AtomicU8::new(u8::MAX))
                .collect(),
            model: Arc::clone(&self.model),
            progress,
            cancel: AtomicBool::new(false),
            holders: AtomicUsize::new(0),
        });
        let worker = Arc::clone(&job);
        let tree = Arc::clone(&self.tree);
        std::thread::Builder::new()
            .name("shadows".into())
            .spawn(move || worker.run(&tree, light, mode))
            .map_err(|_| LightError::Busy)?;
        let lease = JobLease::new(&job);
        jobs.push((key, job));
        Ok(lease)
    }

    /// Cached computations still running (neither complete nor cancelled).
    pub fn running(&self) -> usize {
        self.jobs.lock().map_or(0, |jobs| {
            jobs.iter()
                .filter(|(_, j)| !j.is_complete() && !j.cancel.load(Ordering::Relaxed))
                .count()
        })
    }

    /// Lights with a computation cached.
    pub fn cached_lights(&self) -> usize {
        self.jobs.lock().map_or(0, |j| j.len())
    }
}

impl std::fmt::Debug for ModelShadows {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelShadows")
            .field("model", &self.model.name())
            .field("cached_lights", &self.cached_lights())
            .finish()
    }
}

impl Drop for ModelShadows {
    fn drop(&mut self) {
        if let Ok(jobs) = self.jobs.lock() {
            for (_, job) in jobs.iter() {
                job.cancel.store(true, Ordering::Relaxed);
            }
        }
    }
}
