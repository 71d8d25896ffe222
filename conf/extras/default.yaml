# Process-level conveniences.
print_config: false    # print the resolved config at start
ignore_warnings: true  # silence noisy third-party warnings (Lightning's num_workers hints, ...)
torch_threads: null    # torch.set_num_threads; null leaves torch's default
