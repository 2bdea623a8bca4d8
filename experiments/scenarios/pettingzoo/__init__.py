"""PettingZoo both ways: any ``ParallelEnv`` as a decoynet world with policy agents, and
the honeypot as a ``ParallelEnv``; the plug-in is :data:`scenario.SCENARIO`."""
