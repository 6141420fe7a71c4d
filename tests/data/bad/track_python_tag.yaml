name: !!python/object/apply:os.system ['true']
