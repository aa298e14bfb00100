//! The navigation and trajectory planning of the paper's section III-A: quintic Bezier
//! splines through timed waypoints, the time allocation of Algorithm 1, and the fixed-size
//! trajectory the whole-body controller samples at 1 kHz.

pub mod costmap;
pub mod exact;
pub mod footprint;
pub mod goal;
pub mod heuristic;
pub mod monitor;
pub mod obstacles;
pub mod planner;
pub mod radix_heap;
pub mod replan;
pub mod spline;
pub mod task;
pub mod timing;
pub mod trajectory;
