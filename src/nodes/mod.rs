//! The graph's nodes. Each is two halves:
//!
//! - the **node**: its task and the per-node logic around it, a typed input, a typed output
//!   and a `step` between them; it names no transport and no device, and is what both
//!   executors and the tests step;
//! - its **edge**: the ports of its topics (on either bus) and the devices it owns (on
//!   whichever backend the config chose), which fill the input and carry the output away. The
//!   HAL is here, at the edge, as ros2_control's `read -> update -> write`.
//!
//! [`Running`] puts the two together into one cycle; the executors run cycles.

pub mod arm;
pub mod base;
pub mod devices;
pub mod followme;
pub mod localization;
pub mod map;
pub mod planner;
pub mod vision;
pub mod wire;
pub mod world;

use moca_hal::devices::HalError;

/// A node: a typed input, a typed output, and one step between them.
pub trait Node {
    /// What one step reads.
    type Input: Default;
    /// What one step decides.
    type Output: Default;
    /// One step at `now_ns` (the executor's clock). Allocates nothing, takes no lock, does
    /// no I/O.
    fn step(&mut self, now_ns: u64, input: &Self::Input, output: &mut Self::Output);
    /// The node has finished its work: the run ends (the world, when the scenario's time is
    /// up).
    fn finished(&self) -> bool {
        false
    }
}

/// What an edge's read found.
#[derive(Debug, Clone, PartialEq)]
pub enum Read {
    /// The input is filled: step.
    Ready,
    /// The input is filled with the node's device's new data, released at this time (ns): step
    /// (a device-paced node's cycle starts here).
    Released(u64),
    /// The device had nothing this cycle (it timed out, or a replay ended): no step, no
    /// output, as the FCI sends no command without a state.
    Idle,
    /// A device failed, or what the node waits for never came: the node cannot go on. Its
    /// outputs go stale, and the nodes that read them take their safe output.
    Failed(HalError),
}

/// A node's edge: its ports and its devices.
pub trait Edge {
    /// The node's input.
    type Input;
    /// The node's output.
    type Output;
    /// Fills `input` from the devices and the ports at `now_ns`; a device-paced edge blocks
    /// here until its device's next data (up to the device's timeout).
    fn read(&mut self, now_ns: u64, input: &mut Self::Input) -> Read;
    /// Sends `output` to the devices and the ports.
    fn write(&mut self, now_ns: u64, output: &Self::Output);
    /// The node stops, at `now_ns`: sends its actuators' safe command. The base commands zero
    /// velocity; the arm sends nothing, for the Panda (and the sim world, 5 ms after the last
    /// torque) stops the arm itself when commands stop.
    fn stop(&mut self, _now_ns: u64) {}
}

/// A node with its edge and its preallocated input and output.
pub struct Running<N: Node, E> {
    /// The node.
    pub node: N,
    /// Its edge.
    pub edge: E,
    input: Box<N::Input>,
    output: Box<N::Output>,
}

impl<N: Node, E: Edge<Input = N::Input, Output = N::Output>> Running<N, E> {
    /// `node` on `edge`.
    pub fn new(node: N, edge: E) -> Self {
        Self {
            node,
            edge,
            input: Box::default(),
            output: Box::default(),
        }
    }

    /// The last output (for tests and the executors' reports).
    pub fn output(&self) -> &N::Output {
        &self.output
    }
}

/// A running node, whatever its type: what the executors hold.
pub trait Cycle {
    /// Fills the node's input from its edge at `now_ns` (a device-paced node's edge blocks
    /// for its device here).
    fn read(&mut self, now_ns: u64) -> Read;
    /// Steps the node on the input of the last read, at `now_ns`, and writes its output.
    fn step(&mut self, now_ns: u64);
    /// The node has finished its work.
    fn finished(&self) -> bool;
    /// The node stops at `now_ns`: its edge sends its actuators' safe command.
    fn stop(&mut self, now_ns: u64);
    /// One cycle at `now_ns`: read, step, write; the step runs at the device's release time
    /// when the read found one. Returns what the read found.
    fn cycle(&mut self, now_ns: u64) -> Read {
        let read = self.read(now_ns);
        match read {
            Read::Ready => self.step(now_ns),
            Read::Released(at) => self.step(at),
            Read::Idle | Read::Failed(_) => {}
        }
        read
    }
}

impl<N: Node, E: Edge<Input = N::Input, Output = N::Output>> Cycle for Running<N, E> {
    fn read(&mut self, now_ns: u64) -> Read {
        self.edge.read(now_ns, &mut self.input)
    }

    fn step(&mut self, now_ns: u64) {
        self.node.step(now_ns, &self.input, &mut self.output);
        self.edge.write(now_ns, &self.output);
    }

    fn finished(&self) -> bool {
        self.node.finished()
    }

    fn stop(&mut self, now_ns: u64) {
        self.edge.stop(now_ns);
    }
}

/// Seconds of the executor's clock: the clock trajectories start and are sampled on.
pub fn seconds(now_ns: u64) -> f64 {
    now_ns as f64 * 1e-9
}
