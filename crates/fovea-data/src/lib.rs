//! # fovea-data
//!
//! Datasets of demonstrations with gaze. So far: [`gaze`], the one synchronisation of gaze
//! samples to recorded frames that scripted collection and teleoperation share. The LeRobot
//! writer and reader and the training-sample cache join this crate next (issue 3).
#![warn(missing_docs)]

pub mod gaze;
