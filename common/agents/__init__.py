"""ObjectNav agents and the harness that runs them (issue 4): one interface, one episode loop."""
