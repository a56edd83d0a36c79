"""The paper's scripted perching pipeline: MINCO planning, flatness (MPC and throttle control to come)."""
