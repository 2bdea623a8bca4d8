"""Repeated normal-form games: players that learn by regret matching, and the CCE and CE
gaps of their play; the plug-in is :data:`scenario.SCENARIO`."""
