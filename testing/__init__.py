"""armgen.testing: independent references (a numpy DH chain, a Pinocchio builder) shared by tests/ and bench/."""
