pub mod detected;
pub mod independent;
pub mod locate_scene;
pub mod scene;
