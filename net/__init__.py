"""The farm's edge to the outside, below the server, the worker and the dashboard: Zenoh
sessions made from the command line's connection settings (`session`), and logging (`logs`)."""
