//! The gRPC services: thin adapters from the generated traits to the
//! coordinator, converting its errors to statuses through the one mapping in
//! `error.rs`.

use std::sync::Arc;
use std::time::Duration;

use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

use super::Coordinator;
use seeker_proto as proto;
use seeker_proto::control_service_server::ControlService;
use seeker_proto::worker_service_server::WorkerService;
use seeker_store::{RunControl, Store};

/// The shortest interval `WatchProgress` honours.
const MIN_WATCH_INTERVAL: Duration = Duration::from_millis(100);

/// The worker-facing service.
pub struct WorkerSvc<S: Store> {
    pub(super) core: Arc<Coordinator<S>>,
}

/// The operator-facing service.
pub struct ControlSvc<S: Store> {
    pub(super) core: Arc<Coordinator<S>>,
}

#[tonic::async_trait]
impl<S: Store> WorkerService for WorkerSvc<S> {
    async fn register(
        &self,
        request: Request<proto::RegisterRequest>,
    ) -> Result<Response<proto::RegisterResponse>, Status> {
        let r = request.into_inner();
        let (worker_id, lease_ttl_ms, run_spec) = self
            .core
            .register(&r.name, r.threads, r.evaluator.as_ref(), &r.local_key)
            .await?;
        Ok(Response::new(proto::RegisterResponse {
            worker_id,
            lease_ttl_ms,
            run_spec,
        }))
    }

    async fn lease(
        &self,
        request: Request<proto::LeaseRequest>,
    ) -> Result<Response<proto::LeaseResponse>, Status> {
        let r = request.into_inner();
        let reply = self.core.lease(r.worker_id, r.max_jobs).await?;
        Ok(Response::new(proto::LeaseResponse {
            jobs: reply.jobs,
            run_state: reply.run_state as i32,
            retry_after_ms: reply.retry_after_ms,
        }))
    }

    async fn heartbeat(
        &self,
        request: Request<proto::HeartbeatRequest>,
    ) -> Result<Response<proto::HeartbeatResponse>, Status> {
        let r = request.into_inner();
        let (lost_lease_ids, state) = self.core.heartbeat(r.worker_id, &r.lease_ids).await?;
        Ok(Response::new(proto::HeartbeatResponse {
            lost_lease_ids,
            run_state: state as i32,
        }))
    }

    async fn complete(
        &self,
        request: Request<proto::CompleteRequest>,
    ) -> Result<Response<proto::CompleteResponse>, Status> {
        let r = request.into_inner();
        // Recording results and the survivor changes they cause must not
        // stop halfway: a worker whose call times out, or a connection that
        // drops, would cancel this future between the two writes. A task
        // runs to the end whether or not anyone waits for its answer.
        let core = Arc::clone(&self.core);
        let task = tokio::spawn(async move { core.complete(r.worker_id, &r.results).await });
        let reply = task
            .await
            .map_err(|e| super::SeekerError::Task(e.to_string()))??;
        Ok(Response::new(reply))
    }

    async fn report_failure(
        &self,
        request: Request<proto::ReportFailureRequest>,
    ) -> Result<Response<proto::ReportFailureResponse>, Status> {
        let r = request.into_inner();
        let failed_permanently = self
            .core
            .report_failure(r.worker_id, r.job_id, &r.lease_id, &r.error)
            .await?;
        Ok(Response::new(proto::ReportFailureResponse {
            failed_permanently,
        }))
    }
}

#[tonic::async_trait]
impl<S: Store> ControlService for ControlSvc<S> {
    async fn status(
        &self,
        _request: Request<proto::StatusRequest>,
    ) -> Result<Response<proto::StatusResponse>, Status> {
        Ok(Response::new(self.core.status().await?))
    }

    type WatchProgressStream = ReceiverStream<Result<proto::StatusResponse, Status>>;

    async fn watch_progress(
        &self,
        request: Request<proto::WatchProgressRequest>,
    ) -> Result<Response<Self::WatchProgressStream>, Status> {
        let interval = Duration::from_millis(u64::from(request.into_inner().interval_ms))
            .max(MIN_WATCH_INTERVAL);
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let core = Arc::clone(&self.core);
        tokio::spawn(async move {
            let mut ticker = tokio::time::interval(interval);
            loop {
                ticker.tick().await;
                let status = core.status().await.map_err(Status::from);
                let over = match &status {
                    Ok(s) => {
                        s.run_state == proto::RunState::Finished as i32
                            || s.run_state == proto::RunState::Cancelled as i32
                    }
                    Err(_) => true,
                };
                // A closed channel means the client went away.
                if tx.send(status).await.is_err() || over {
                    return;
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    async fn survivors(
        &self,
        request: Request<proto::SurvivorsRequest>,
    ) -> Result<Response<proto::SurvivorsResponse>, Status> {
        let r = request.into_inner();
        let after = r.has_after.then_some(r.after_job_id);
        Ok(Response::new(self.core.survivors(after, r.limit).await?))
    }

    async fn results(
        &self,
        request: Request<proto::ResultsRequest>,
    ) -> Result<Response<proto::ResultsResponse>, Status> {
        let r = request.into_inner();
        let after = r.has_after.then_some(r.after_job_id);
        Ok(Response::new(self.core.results(after, r.limit).await?))
    }

    async fn spec(
        &self,
        _request: Request<proto::SpecRequest>,
    ) -> Result<Response<proto::SpecResponse>, Status> {
        Ok(Response::new(proto::SpecResponse {
            run_spec: self.core.spec().to_string(),
        }))
    }

    async fn cancel(
        &self,
        _request: Request<proto::CancelRequest>,
    ) -> Result<Response<proto::CancelResponse>, Status> {
        self.core.set_control(RunControl::Cancelled).await?;
        Ok(Response::new(proto::CancelResponse {}))
    }

    async fn pause(
        &self,
        _request: Request<proto::PauseRequest>,
    ) -> Result<Response<proto::PauseResponse>, Status> {
        self.core.set_control(RunControl::Paused).await?;
        Ok(Response::new(proto::PauseResponse {}))
    }

    async fn resume(
        &self,
        _request: Request<proto::ResumeRequest>,
    ) -> Result<Response<proto::ResumeResponse>, Status> {
        self.core.set_control(RunControl::Running).await?;
        Ok(Response::new(proto::ResumeResponse {}))
    }
}
