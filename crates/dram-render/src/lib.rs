//! Rendering of conversations and forecasts (under construction).
