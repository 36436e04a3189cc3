"""The paper's reward terms, eqs. (1)-(7), and the companion-position prior."""
