pub fn _placeholder() {}
pub mod agent;
