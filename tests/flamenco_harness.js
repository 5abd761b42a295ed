// A stand-in for Flamenco Manager's job compiler, to check a job type file's compiled task list with node.
//
//   node tests/flamenco_harness.js JOB_TYPE_FILE JOBS.json
//
// JOBS.json is a list of sample jobs, each {"name": ..., "settings": {...}}. The harness prints one JSON
// document: {"job_type": the file's JOB_TYPE, "results": [one per job]}, each result {"tasks": [...],
// "log": [...]} or {"error": message, "tasks": [tasks added before the error], "log": [...]}.
//
// It stands in for the Manager's API (internal/manager/job_compilers: author.go, scripts.go) and mirrors its
// shape and rules, so a file that compiles here behaves the same in the Manager:
// - the file runs as a strict-mode script (goja.Compile(..., strict=true)) in a fresh context with only the
//   Manager's globals that this stand-in provides: `author` and `print` (no require, process, console, path);
// - author.Task(name, type) -> {uuid, name, type, priority: 50, commands, dependencies} with addCommand(command)
//   and addDependency(task); empty name or type is an error, as in the Manager;
// - author.Command(name, parameters, totalStepCount) -> {name, parameters, totalStepCount}; the parameters
//   are copied when the command is made (the Manager converts them to a Go map then);
// - compileJob(job) gets {jobID, name, jobType, priority, status, created, settings, metadata, addTask};
//   job.addTask(task) stores a copy of the task as it is at that moment (Go appends the struct by value), so
//   commands or dependencies added to a task after addTask are lost, as they would be in the Manager;
// - a thrown value is the job's error (the Manager refuses the job with it); every dependency must be a task
//   of the job, or the Manager could not store it.
// Each task is printed as {name, type, priority, commands: [{name, parameters}], dependencies: [task names]}.

"use strict";

const fs = require("fs");
const vm = require("vm");
const crypto = require("crypto");

function makeAuthor() {
    function Task(name, type) {
        if (typeof name !== "string" || typeof type !== "string") {
            throw new TypeError("author.Task(name, type): name and type must be strings");
        }
        if (!name.trim()) {
            throw new Error("author.Task(name, type): name is required");
        }
        if (!type.trim()) {
            throw new Error("author.Task(name, type): type is required");
        }
        const task = {
            uuid: crypto.randomUUID(),
            name: name.trim(),
            type: type.trim(),
            priority: 50,
            commands: [],
            dependencies: [],
            addCommand: function (command) {
                if (!commands.has(command)) {
                    throw new TypeError("task.addCommand(command): not made by author.Command");
                }
                task.commands.push(command);
            },
            addDependency: function (other) {
                if (!tasks.has(other)) {
                    throw new TypeError("task.addDependency(task): not made by author.Task");
                }
                task.dependencies.push(other);
            },
        };
        tasks.add(task);
        return task;
    }

    function Command(name, parameters, totalStepCount) {
        if (typeof name !== "string" || !name) {
            throw new TypeError("author.Command(name, parameters): name must be a non-empty string");
        }
        if (parameters === null || typeof parameters !== "object" || Array.isArray(parameters)) {
            throw new TypeError("author.Command(name, parameters): parameters must be an object");
        }
        const command = {
            name: name,
            parameters: JSON.parse(JSON.stringify(parameters)),
            totalStepCount: totalStepCount || 0,
        };
        commands.add(command);
        return command;
    }

    const tasks = new Set();
    const commands = new Set();
    return { author: { Task: Task, Command: Command }, tasks: tasks };
}

function snapshot(task) {
    return {
        uuid: task.uuid,
        name: task.name,
        type: task.type,
        priority: task.priority,
        commands: task.commands.map(function (c) { return { name: c.name, parameters: c.parameters }; }),
        dependencies: task.dependencies.map(function (d) { return d.uuid; }),
    };
}

function printable(added) {
    const names = {};
    for (const task of added) {
        names[task.uuid] = task.name;
    }
    return added.map(function (task) {
        return {
            name: task.name,
            type: task.type,
            priority: task.priority,
            commands: task.commands,
            dependencies: task.dependencies.map(function (uuid) { return names[uuid]; }),
        };
    });
}

function compileSample(source, filename, sample, jobTypeName) {
    const made = makeAuthor();
    const log = [];
    const context = vm.createContext({
        author: made.author,
        print: function () {
            log.push(Array.prototype.map.call(arguments, String).join(" "));
        },
    });
    // Same line numbers as the file: the directive shares its first line.
    new vm.Script("\"use strict\"; " + source, { filename: filename }).runInContext(context);

    const added = [];
    const job = {
        jobID: crypto.randomUUID(),
        name: sample.name || "sample job",
        jobType: jobTypeName,
        priority: 50,
        status: "under-construction",
        created: new Date(Date.UTC(2026, 0, 1)),
        settings: JSON.parse(JSON.stringify(sample.settings || {})),
        metadata: {},
        addTask: function (task) {
            if (!made.tasks.has(task)) {
                throw new TypeError("job.addTask(task): not made by author.Task");
            }
            added.push(snapshot(task));
        },
    };
    const result = { log: log };
    try {
        vm.runInContext("compileJob", context)(job);
    } catch (error) {
        result.error = error instanceof Error ? error.message : String(error);
    }
    const uuids = new Set(added.map(function (task) { return task.uuid; }));
    for (const task of added) {
        for (const uuid of task.dependencies) {
            if (!uuids.has(uuid) && result.error === undefined) {
                result.error = `harness: task "${task.name}" depends on a task that is not in the job`;
            }
        }
    }
    result.tasks = printable(added);
    return result;
}

function main() {
    const [jobTypeFile, jobsFile] = process.argv.slice(2);
    if (!jobTypeFile || !jobsFile) {
        process.stderr.write("usage: node flamenco_harness.js JOB_TYPE_FILE JOBS.json\n");
        process.exit(2);
    }
    const source = fs.readFileSync(jobTypeFile, "utf8");
    const samples = JSON.parse(fs.readFileSync(jobsFile, "utf8"));
    // The Manager names the job type after the file: "aesthetic_edits.js" -> "aesthetic-edits".
    const base = jobTypeFile.split(/[\\/]/).pop();
    const jobTypeName = base.replace(/\.js$/, "").replace(/_/g, "-");

    const probe = vm.createContext({ author: makeAuthor().author, print: function () {} });
    new vm.Script("\"use strict\"; " + source, { filename: jobTypeFile }).runInContext(probe);
    const jobType = vm.runInContext("JOB_TYPE", probe);
    const hasCompileJob = vm.runInContext("typeof compileJob", probe) === "function";

    const results = samples.map(function (sample) {
        return compileSample(source, jobTypeFile, sample, jobTypeName);
    });
    process.stdout.write(JSON.stringify({
        job_type_name: jobTypeName,
        job_type: JSON.parse(JSON.stringify(jobType)),
        has_compile_job: hasCompileJob,
        results: results,
    }) + "\n");
}

main();
