//! The learner's data sampler: a background thread requests batches from the replay server
//! over `sample`, fills a host batch straight from the response and turns it into tensors,
//! while the learner's thread runs the current update.
//!
//! Asynchronous mode keeps up to [`PREFETCH`] batches ready. Lockstep mode fetches only
//! on demand, so that every request carries the round and the count of priority updates sent
//! before it (the replay server answers only once both have been applied).

use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use crossbeam::channel::{self, Receiver, RecvTimeoutError, Sender};
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::response::Response;

use crate::batch::{DeviceBatch, HostBatch};
use throng_networks::network::device;
use throng_shared::backoff::Backoff;
use throng_shared::config::Config;
use throng_shared::services::{self, Ipc, RunNamespace};
use throng_shared::stop::Stop;
use throng_shared::wire::{SampleRequest, SampleResponseHeader, SampleStatus, SampledTransition};

/// The polls for a sample response: a live server answers within its idle sleep (at most 1 ms),
/// so 20 µs doubling to 400 µs takes an answer soon after it comes without waking this thread
/// every 20 µs meanwhile (see `throng_shared::backoff`).
/// Batches kept ready in asynchronous mode: the next update's, and one behind it.
pub const PREFETCH: usize = 2;
const RESPONSE_POLL: Backoff = Backoff::new(Duration::from_micros(20), Duration::from_micros(400));

/// What the sampler hands over.
pub enum Delivery {
    /// A batch.
    Batch(Box<Fetched>),
    /// Lockstep: the table is below `replay.min_size` for the requested round.
    NotEnoughData,
}

/// A batch ready for an update.
pub struct Fetched {
    /// The tensors.
    pub batch: DeviceBatch,
    /// Time the sampler waited for the replay server (not enough data, rate limited).
    pub server_wait: Duration,
}

/// What lockstep mode asks for.
#[derive(Debug, Clone, Copy)]
pub struct Demand {
    /// The round that must be inserted.
    pub min_round: u64,
    /// Priority messages sent before this request.
    pub priority_updates_sent: u64,
}

/// The running sampler.
pub struct Sampler {
    batches: Receiver<Result<Delivery>>,
    demands: Option<Sender<Demand>>,
    /// The thread's own stop, requested when the sampler is dropped (not the process's: the
    /// learner, not a signal, decides when its data stops).
    stop: Stop,
    handle: Option<JoinHandle<()>>,
}

impl Sampler {
    /// Starts the sampler of `config` in `ns`.
    pub fn spawn(config: &Config, ns: &RunNamespace) -> Self {
        let lockstep = config.lockstep.enabled;
        let depth = if lockstep {
            1
        } else {
            PREFETCH.min(services::MAX_REQUESTS_IN_FLIGHT)
        };
        let (tx, batches) = channel::bounded(depth);
        let (demand_tx, demand_rx) = if lockstep {
            let (t, r) = channel::unbounded();
            (Some(t), Some(r))
        } else {
            (None, None)
        };
        let stop = Stop::manual();
        let (config, ns, flag) = (config.clone(), ns.clone(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("learner-sampler".into())
            .spawn(move || {
                if let Err(e) = fetch_loop(&config, &ns, &tx, demand_rx.as_ref(), &flag) {
                    let _ = tx.send(Err(e));
                }
            })
            .ok();
        Self {
            batches,
            demands: demand_tx,
            stop,
            handle,
        }
    }

    /// Lockstep: asks for the next batch.
    pub fn demand(&self, demand: Demand) {
        if let Some(tx) = &self.demands {
            let _ = tx.send(demand);
        }
    }

    /// The next batch, or `None` if none arrived within `timeout`.
    pub fn next(&self, timeout: Duration) -> Result<Option<Delivery>> {
        match self.batches.recv_timeout(timeout) {
            Ok(fetched) => fetched.map(Some),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => bail!("the learner's data sampler stopped"),
        }
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        self.stop.request();
        // Unblocks a thread waiting to hand over a batch.
        while self.batches.try_recv().is_ok() {}
        self.demands = None;
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}

/// The sampler's port on `sample`.
type SampleClient = Client<Ipc, SampleRequest, (), [SampledTransition], SampleResponseHeader>;
/// A request sent on it, until its answer is read.
type SamplePending =
    PendingResponse<Ipc, SampleRequest, (), [SampledTransition], SampleResponseHeader>;

/// What one sample request came to.
enum Answer {
    /// The replay server's answer, and the request it answers (dropped after it).
    Response(
        Response<Ipc, [SampledTransition], SampleResponseHeader>,
        SamplePending,
    ),
    /// None: no replay server (yet, or it is restarting), or one that died holding the
    /// request (a live one answers at once).
    Unanswered,
    /// The learner is stopping.
    Stopped,
}

/// Sends `request` and waits up to `timeout` for its answer.
fn ask(
    client: &SampleClient,
    request: SampleRequest,
    timeout: Duration,
    stop: &Stop,
) -> Result<Answer> {
    // Checked before every request too: a live server that answers at once (not enough data
    // yet) must not keep the sampler from stopping.
    if stop.requested() {
        return Ok(Answer::Stopped);
    }
    let attempt = Instant::now();
    let pending = client
        .send_copy(request)
        .context("sending a sample request")?;
    let mut poll = RESPONSE_POLL;
    loop {
        if let Some(response) = pending.receive().context("receiving a sample response")? {
            return Ok(Answer::Response(response, pending));
        }
        if stop.requested() {
            return Ok(Answer::Stopped);
        }
        if pending.number_of_server_connections() == 0 || attempt.elapsed() >= timeout {
            return Ok(Answer::Unanswered);
        }
        poll.sleep();
    }
}

fn fetch_loop(
    config: &Config,
    ns: &RunNamespace,
    tx: &Sender<Result<Delivery>>,
    demands: Option<&Receiver<Demand>>,
    stop: &Stop,
) -> Result<()> {
    let node = ns.node("learner-sampler")?;
    let client = services::open_sample(&node, ns, config)?
        .client_builder()
        .create()
        .context("creating the sample client")?;
    let device = device(config.learner.backend);
    let mut host = HostBatch::new(config);
    let batch_size = config.batch_size() as u32;
    let response_timeout = Duration::from_secs_f64(config.services.send_timeout);
    'request: while !stop.requested() {
        let demand = match demands {
            Some(rx) => match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(d) => Some(d),
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            },
            None => None,
        };
        let request = SampleRequest {
            batch_size,
            reserved: 0,
            beta: -1.0,
            min_round: demand.map_or(0, |d| d.min_round),
            priority_updates_sent: demand.map_or(0, |d| d.priority_updates_sent),
        };
        let mut server_wait = Duration::ZERO;
        loop {
            let attempt = Instant::now();
            // The request outlives its response, as iceoryx2 hands them out.
            let (_pending, response) = match ask(&client, request, response_timeout, stop)? {
                Answer::Response(response, pending) => (pending, response),
                Answer::Unanswered => {
                    std::thread::sleep(Duration::from_millis(20));
                    server_wait += attempt.elapsed();
                    continue;
                }
                Answer::Stopped => return Ok(()),
            };
            let status = response.user_header().status;
            if status == SampleStatus::Ok as u32 {
                host.fill(response.payload());
                break;
            }
            if status == SampleStatus::Refused as u32 {
                bail!("the replay server refused a sample of {batch_size}");
            }
            if demand.is_some() && status == SampleStatus::NotEnoughData as u32 {
                // Lockstep: the round is in and still too small; the learner skips the round.
                drop(response);
                if tx.send(Ok(Delivery::NotEnoughData)).is_err() {
                    return Ok(());
                }
                continue 'request;
            }
            drop(response);
            std::thread::sleep(Duration::from_millis(1));
            server_wait += attempt.elapsed();
        }
        let fetched = Fetched {
            batch: host.to_device(&device),
            server_wait,
        };
        if tx.send(Ok(Delivery::Batch(Box::new(fetched)))).is_err() {
            return Ok(());
        }
    }
    Ok(())
}
