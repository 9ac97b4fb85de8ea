//! A job as the API shows it (`GET /v1/jobs/{id}`, campaign views, reports): its stored
//! record, the summary of its rows, and, while its search runs in this process, where the
//! search is ([`Jobs::view`]).

use super::Jobs;
use crate::error::Result;
use crate::objective::Objective;
use crate::spec::DensityMap;
use crate::store::{EvaluationSummary, JobFilter, JobRecord, Store};

/// The stored view of `job` (no progress: see [`Jobs::view`]).
pub async fn stored_view(store: &Store, job: &JobRecord) -> Result<proto::Job> {
    Ok(view_of(job, store.evaluation_summary(&job.id).await?))
}

/// The view of `job` whose rows `summary` describes.
pub fn view_of(job: &JobRecord, summary: EvaluationSummary) -> proto::Job {
    let (nfev, nit) = match &job.result {
        Some(r) => (r.nfev, r.nit),
        None => (summary.rows, 0),
    };
    let request: Option<proto::JobRequest> = serde_json::from_str(&job.spec).ok();
    let objective = request
        .as_ref()
        .and_then(|r| Objective::new(r.band.as_ref(), r.objective.as_ref()).ok());
    let filter = objective.as_ref().filter(|o| o.is_filter());
    let mut best = summary.best;
    if let (Some(o), Some(b), Some(l), Some(l0)) =
        (filter, best.as_mut(), &summary.best_energies, &job.baseline)
    {
        let l: Vec<Option<f64>> = l.iter().map(|&v| Some(v)).collect();
        b.terms = o.terms(&l, l0);
    }
    proto::Job {
        id: job.id.clone(),
        name: job.name.clone(),
        status: job.status,
        created_at: job.created_at.clone(),
        // Evaluation rows do not touch the job row; the newest of both is the last change.
        updated_at: match summary.last_created_at {
            Some(l) if l > job.updated_at => l,
            _ => job.updated_at.clone(),
        },
        nfev,
        nit,
        baseline: job.baseline.as_ref().and_then(|b| b.first().copied()),
        baselines: filter.and(job.baseline.clone()),
        best,
        result: job.result.clone().map(|r| with_densities(job, r)),
        error: job.error.clone(),
        progress: None,
        request: request.map(shown),
    }
}

/// The stored request as the view shows it: the stored form leaves out the one default
/// that changes nothing stored (a global search's `polish_method`, Powell), so that
/// requests stored before it existed keep matching; the view names it.
fn shown(mut r: proto::JobRequest) -> proto::JobRequest {
    let o = &mut r.optimizer;
    if o.method == proto::OptimizerMethod::Global && o.polish_method.is_none() {
        o.polish_method = Some(proto::PolishMethod::Powell);
    }
    r
}

/// A result stored before results kept their densities gets `d(x)` over the job's
/// `density_range` (what a Powell search evaluated at `x`).
fn with_densities(job: &JobRecord, mut r: proto::JobResult) -> proto::JobResult {
    if r.densities.is_empty() && !r.x.is_empty() {
        if let Ok(request) = serde_json::from_str::<proto::JobRequest>(&job.spec) {
            r.densities = DensityMap::new(request.experiment.density_range).densities(&r.x);
        }
    }
    r
}

impl Jobs {
    /// Where `job`'s search is, once it runs (a queued job waiting for its turn has none).
    fn live_progress(&self, job: &JobRecord) -> Option<proto::JobProgress> {
        (job.status == proto::JobStatus::Running)
            .then(|| self.progress(&job.id))
            .flatten()
    }

    /// The view of `job`: [`stored_view`] with the progress of its search if it runs here.
    pub async fn view(&self, job: &JobRecord) -> Result<proto::Job> {
        let mut view = stored_view(&self.inner.store, job).await?;
        view.progress = self.live_progress(job);
        Ok(view)
    }

    /// One page of jobs as [`Store::job_page`] lists them, each with its progress.
    pub async fn page(&self, filter: &JobFilter<'_>) -> Result<Vec<proto::Job>> {
        let page = self.inner.store.job_page(filter).await?;
        Ok(page
            .into_iter()
            .map(|(job, summary)| {
                let mut view = view_of(&job, summary);
                view.progress = self.live_progress(&job);
                view
            })
            .collect())
    }
}
