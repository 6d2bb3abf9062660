from doorlog.cli.main import main

main()
