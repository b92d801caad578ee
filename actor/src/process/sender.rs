//! The actor's side of the `transitions/<actor>` service: transitions batched into numbered
//! [`TransitionBatch`]es, sent with back-pressure, and held in a bounded retry buffer while no
//! replay server listens; when that buffer is full the actor waits ([`TransitionSender::must_hold`])
//! instead of dropping, so a replay server's absence costs time, not transitions.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::PortFactory as _;
use throng_shared::run::CounterFile;
use throng_shared::services::{self, Ipc, PubSubPort};
use throng_shared::wire::{Transition, TransitionBatch};

/// Batches transitions into numbered `TransitionBatch`es and sends them, holding what no
/// replay server could take in a bounded retry buffer.
pub struct TransitionSender {
    publisher: Publisher<Ipc, TransitionBatch, ()>,
    service: PubSubPort<TransitionBatch>,
    staging: Box<TransitionBatch>,
    retry: VecDeque<Box<TransitionBatch>>,
    retry_capacity: usize,
    sequence: u64,
    sealed: u64,
    /// `sealed`, kept in the run's reports so that it survives a kill.
    sent_counter: CounterFile,
    /// Transitions dropped (retry buffer full, or given up while stopping).
    pub report_dropped: u64,
    /// Time spent blocked sending.
    pub send_wait: Duration,
}

impl TransitionSender {
    /// A sender on `publisher` of `service`, numbering from 0, holding up to `retry_capacity`
    /// transitions while no replay server listens, and counting what it sealed in
    /// `sent_counter`.
    pub fn new(
        publisher: Publisher<Ipc, TransitionBatch, ()>,
        service: PubSubPort<TransitionBatch>,
        staging: Box<TransitionBatch>,
        retry_capacity: usize,
        sent_counter: CounterFile,
    ) -> Self {
        Self {
            publisher,
            service,
            staging,
            retry: VecDeque::new(),
            retry_capacity,
            sequence: 0,
            sealed: 0,
            sent_counter,
            report_dropped: 0,
            send_wait: Duration::ZERO,
        }
    }

    /// Adds `transition` to the batch being filled, sending the batch once it is full.
    pub fn push(&mut self, transition: Transition, policy_version: u64, round: u64) -> Result<()> {
        let b = &mut self.staging;
        b.transitions[b.len as usize] = transition;
        b.len += 1;
        if b.len as usize == b.transitions.len() {
            self.seal_and_send(0, policy_version, round)?;
        }
        Ok(())
    }

    /// Numbers the staging batch and sends it, or queues a copy when no replay server listens
    /// (or older batches still wait).
    pub fn seal_and_send(&mut self, flags: u32, policy_version: u64, round: u64) -> Result<()> {
        let b = &mut self.staging;
        b.flags = flags;
        b.sequence = self.sequence;
        b.sent_before = self.sealed;
        b.policy_version = policy_version;
        b.round = round;
        self.sequence += 1;
        self.sealed += u64::from(b.len);
        self.sent_counter
            .set(self.sealed)
            .context("updating the sent counter")?;
        self.drain()?;
        if self.retry.is_empty() && self.listening() {
            if !send(&self.publisher, &self.staging, &mut self.send_wait)? {
                self.report_dropped += u64::from(self.staging.len);
            }
        } else {
            self.retry.push_back(self.staging.clone());
            // Bounded: beyond the capacity the oldest queued batches are dropped and counted
            // (the replay server sees the gap in their sequence and counts them lost too).
            let mut held: usize = self.retry.iter().map(|b| b.len as usize).sum();
            while held > self.retry_capacity {
                if let Some(dropped) = self.retry.pop_front() {
                    held -= dropped.len as usize;
                    self.report_dropped += u64::from(dropped.len);
                }
            }
        }
        self.staging.len = 0;
        Ok(())
    }

    /// Transitions sealed into batches so far (sent, queued or dropped).
    pub fn sealed(&self) -> u64 {
        self.sealed
    }

    /// Batches sealed so far.
    pub fn batches(&self) -> u64 {
        self.sequence
    }

    /// Transitions in the batch being filled.
    pub fn staged(&self) -> u32 {
        self.staging.len
    }

    /// Transitions queued for a replay server to come back.
    pub fn held(&self) -> u64 {
        self.retry.iter().map(|b| u64::from(b.len)).sum()
    }

    /// Whether the actor must wait before making `next` more transitions: no replay server
    /// listens and the retry buffer could not hold them.
    pub fn must_hold(&self, next: u64) -> bool {
        !self.retry.is_empty()
            && self.held() + u64::from(self.staging.len) + next > self.retry_capacity as u64
            && !self.listening()
    }

    fn listening(&self) -> bool {
        self.service.dynamic_config().number_of_subscribers() > 0
    }

    /// Sends queued batches, oldest first, while a replay server is subscribed (nothing to do,
    /// and nothing checked, when none are queued).
    pub fn drain(&mut self) -> Result<()> {
        while let Some(batch) = self.retry.front() {
            if !self.listening() {
                return Ok(());
            }
            if !send(&self.publisher, batch, &mut self.send_wait)? {
                self.report_dropped += u64::from(batch.len);
            }
            self.retry.pop_front();
        }
        Ok(())
    }
}

/// Copies `batch` into shared memory and sends it, blocking while the subscriber's buffer is
/// full (back-pressure); the time blocked is added to `wait`. Returns false when a stopping
/// actor gave up waiting (the batch is then not delivered).
fn send(
    publisher: &Publisher<Ipc, TransitionBatch, ()>,
    batch: &TransitionBatch,
    wait: &mut Duration,
) -> Result<bool> {
    let start = Instant::now();
    let result = services::send_retrying(publisher, batch);
    *wait += start.elapsed();
    match result {
        Ok(0) => {
            // The subscriber left between the check and the send: the replay server counts the
            // batch as lost by its sequence gap when it comes back.
            tracing::warn!("a transitions batch found no subscriber");
            Ok(true)
        }
        Ok(_) => Ok(true),
        Err(iceoryx2::port::SendError::UnableToDeliver) => Ok(false),
        Err(e) => Err(e).context("sending transitions"),
    }
}
