// SPDX-License-Identifier: GPL-3.0-or-later
//
// Aesthetic Edits batch: a Flamenco job type that applies one edit script to many shots, one Blender task per
// shot, each running the extension's own command:
//
//   blender --background --disable-autoexec -c aesthetic_edits shot --script S
//           (--output OUT/<name>.blend | --in-place) --report REPORT [--dry-run] SHOT.blend
//
// Install: copy this file into the `scripts` folder next to the `flamenco-manager` executable and restart the
// Manager; the job type is then listed as "Aesthetic Edits batch" in the Flamenco add-on (see README.md,
// "Flamenco"). The Manager runs this file in its embedded JavaScript engine (goja, strict mode): plain ES2015,
// no Node modules. It uses only the globals the Manager provides: `author` and `print`.

const JOB_TYPE = {
    label: "Aesthetic Edits batch",
    description: "Apply an Aesthetic Edits script to many shots, one Blender task per shot",
    settings: [
        { key: "script", label: "Edit Script", type: "string", subtype: "file_path", required: true,
          description: "Edit script (.toml or .json), as an absolute path the workers can read" },
        { key: "shots", label: "Shots", type: "string", required: true,
          description: "Absolute paths of the .blend shots to edit, separated by ';' (or one per line)" },
        { key: "output", label: "Output Folder", type: "string", subtype: "dir_path",
          description: "Folder for the edited shots (<name>.blend) and their reports (reports/<name>.report.json)" },
        { key: "in_place", label: "In Place", type: "bool", default: false,
          description: "Overwrite each shot with its edited version instead of writing to the output folder" },
        { key: "dry_run", label: "Dry Run", type: "bool", default: false,
          description: "Check the script against every shot and report what would change, writing no .blend" },
        { key: "timeout", label: "Timeout (s)", type: "int32", default: 3600, propargs: { min: 0 },
          description: "Seconds one shot may take before its Blender is stopped (0: no limit)" },
        { key: "blender_cmd", label: "Blender", type: "string", default: "{blender}",
          description: "Blender executable on the workers; the Manager's {blender} variable by default" },
    ],
};

// Blender's own options before the command. Not the Manager's {blenderArgs}: its default "-b -y" turns on
// auto-running of Python in .blend files. The command opens each shot with auto-run off; -Y keeps it off even
// where a worker's preferences turn it on.
const BLENDER_OPTIONS = ["--background", "--disable-autoexec"];
const COMMAND = ["-c", "aesthetic_edits", "shot"];
const REPORTS_FOLDER = "reports";
const REPORT_SUFFIX = ".report.json";
const REPORT_BESIDE_SHOT_SUFFIX = ".aesthetic_edits.report.json";

function compileJob(job) {
    // Everything is checked before any task is authored: bad settings give one clear error and no tasks.
    const plan = planBatch(job.settings || {});

    const shotTasks = [];
    for (const shot of plan.shots) {
        shotTasks.push(authorShotTask(plan, shot));
    }
    const summaryTask = authorSummaryTask(plan);
    for (const task of shotTasks) {
        job.addTask(task);
        summaryTask.addDependency(task);
    }
    job.addTask(summaryTask);
    print("Aesthetic Edits batch:", plan.shots.length, "shot tasks and a summary task");
}

// ---------------------------------------------------------------------------------------------------------------
// Settings

function planBatch(settings) {
    const script = textSetting(settings, "script");
    if (!script) {
        throw "Edit Script is empty: give the path of a .toml or .json edit script";
    }
    checkAbsolute("Edit Script", script);
    if (!/\.(toml|json)$/i.test(script)) {
        throw `Edit Script must be a .toml or .json file, not "${script}"`;
    }

    const inPlace = boolSetting(settings, "in_place");
    const dryRun = boolSetting(settings, "dry_run");
    let output = textSetting(settings, "output");
    if (output) {
        checkAbsolute("Output Folder", output);
        output = withoutTrailingSeparator(output);
    } else if (!inPlace) {
        throw "Output Folder is empty: give a folder for the edited shots, or tick In Place to overwrite them";
    }

    const timeout = timeoutSetting(settings);
    const blender = textSetting(settings, "blender_cmd");
    if (!blender) {
        throw "Blender is empty: give the Blender executable, e.g. {blender}";
    }

    const paths = shotList(textSetting(settings, "shots"));
    const names = uniqueNames(paths);
    const shots = [];
    for (let i = 0; i < paths.length; i++) {
        const stem = names[i].slice(0, -".blend".length);
        shots.push({
            path: paths[i],
            name: names[i],
            output: inPlace ? null : joinPath(output, names[i]),
            report: output ? joinPath(joinPath(output, REPORTS_FOLDER), stem + REPORT_SUFFIX)
                           : besideShot(paths[i], REPORT_BESIDE_SHOT_SUFFIX),
            task: "edit-" + stem,
        });
    }
    checkNoShotOverwritten(shots);
    return { script: script, output: output, inPlace: inPlace, dryRun: dryRun, timeout: timeout,
             blender: blender, shots: shots };
}

// A setting the job leaves out (an API submission may) takes the job type's default.
function textSetting(settings, key) {
    const value = settings[key];
    if (value === undefined || value === null) {
        return defaultOf(key) || "";
    }
    if (typeof value !== "string") {
        throw `${labelOf(key)} must be text, not ${JSON.stringify(value)}`;
    }
    return value.trim();
}

function boolSetting(settings, key) {
    const value = settings[key];
    if (value === undefined || value === null) {
        return defaultOf(key);
    }
    if (typeof value !== "boolean") {
        throw `${labelOf(key)} must be true or false, not ${JSON.stringify(value)}`;
    }
    return value;
}

function timeoutSetting(settings) {
    let value = settings.timeout;
    if (value === undefined || value === null) {
        value = defaultOf("timeout");
    }
    if (typeof value !== "number" || !isFinite(value) || value < 0 || Math.floor(value) !== value) {
        throw `Timeout must be a whole number of seconds, 0 or more (0: no limit), not ${JSON.stringify(value)}`;
    }
    return value;
}

function settingOf(key) {
    for (const setting of JOB_TYPE.settings) {
        if (setting.key === key) {
            return setting;
        }
    }
    throw `internal error: no setting "${key}"`;
}

function labelOf(key) {
    return settingOf(key).label;
}

function defaultOf(key) {
    return settingOf(key).default;
}

// One path per line when there are several lines (a path may then hold ';'), otherwise separated by ';'.
// Surrounding spaces and one pair of double quotes (Windows "Copy as path") are dropped; empty entries skipped.
function shotList(text) {
    const entries = /[\r\n]/.test(text) ? text.split(/\r\n|\r|\n/) : text.split(";");
    const shots = [];
    const seen = Object.create(null);
    for (let entry of entries) {
        entry = entry.trim();
        if (entry.length >= 2 && entry.charAt(0) === "\"" && entry.charAt(entry.length - 1) === "\"") {
            entry = entry.slice(1, -1).trim();
        }
        if (!entry) {
            continue;
        }
        checkAbsolute("Shot", entry);
        if (!/\.blend$/i.test(entry)) {
            throw `Shot "${entry}" is not a .blend file`;
        }
        const key = sameFileKey(entry);
        if (seen[key] !== undefined) {
            throw `Shot "${entry}" is listed twice (also as "${seen[key]}"): each shot can be edited once per job`;
        }
        seen[key] = entry;
        shots.push(entry);
    }
    if (shots.length === 0) {
        throw "Shots is empty: give the .blend files to edit, separated by ';' or one per line";
    }
    return shots;
}

// With outputs in a folder, no output (and no report) may land on a listed shot: inputs are only ever
// overwritten with In Place. Compared without case, as on Windows and macOS.
function checkNoShotOverwritten(shots) {
    const inputs = Object.create(null);
    for (const shot of shots) {
        inputs[sameFileKey(shot.path).toLowerCase()] = shot.path;
    }
    for (const shot of shots) {
        for (const written of [shot.output, shot.report]) {
            const input = written === null ? undefined : inputs[sameFileKey(written).toLowerCase()];
            if (input !== undefined) {
                throw `Output Folder would overwrite the shot "${input}": choose another folder, or tick In Place`;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Paths. Workers may run another system than the Manager, so both '/' and '\' separate folders.

function checkAbsolute(what, path) {
    if (path.slice(0, 2) === "//") {
        throw `${what} "${path}" is relative to the open .blend file ('//'), which the workers do not have: ` +
              "give an absolute path (untick Relative Path in the file browser)";
    }
    const absolute = path.charAt(0) === "/" || path.slice(0, 2) === "\\\\" || /^[A-Za-z]:[\\/]/.test(path) ||
                     /^\{[^{}]+\}/.test(path);
    if (!absolute) {
        throw `${what} "${path}" is not an absolute path: the workers run in folders of their own`;
    }
}

function separatorOf(path) {
    return path.indexOf("\\") >= 0 && path.indexOf("/") < 0 ? "\\" : "/";
}

function withoutTrailingSeparator(path) {
    while (path.length > 1 && /[\\/]$/.test(path) && !/^[A-Za-z]:[\\/]$/.test(path)) {
        path = path.slice(0, -1);
    }
    return path;
}

function joinPath(folder, name) {
    return /[\\/]$/.test(folder) ? folder + name : folder + separatorOf(folder) + name;
}

function besideShot(shot, suffix) {
    return shot.slice(0, -".blend".length) + suffix;
}

function pathParts(path) {
    return path.split(/[\\/]+/).filter(function (part) { return part.length > 0; });
}

function sameFileKey(path) {
    return pathParts(path).join("/");
}

// A shot's output keeps its file name. Shots whose file names clash (without case, as output folders on Windows
// and macOS compare them) take as many of their parent folders as tell them apart: /a/sq010/sh010.blend and
// /a/sq020/sh010.blend become sq010_sh010.blend and sq020_sh010.blend. Names still equal after every folder get
// -2, -3, ... in list order.
function uniqueNames(paths) {
    const parts = paths.map(pathParts);
    const depth = paths.map(function () { return 1; });
    for (;;) {
        const names = parts.map(function (p, i) { return nameFrom(p, depth[i]); });
        let grew = false;
        for (const group of clashes(names)) {
            for (const i of group) {
                if (depth[i] < parts[i].length) {
                    depth[i] += 1;
                    grew = true;
                }
            }
        }
        if (!grew) {
            return numbered(names);
        }
    }
}

// Folder names carry no Flamenco variable braces or drive colons into file names.
function nameFrom(parts, depth) {
    return parts.slice(-depth).map(function (part) { return part.replace(/[{}:]/g, ""); }).join("_");
}

function clashes(names) {
    const byKey = Object.create(null);
    names.forEach(function (name, i) {
        const key = name.toLowerCase();
        (byKey[key] = byKey[key] || []).push(i);
    });
    return Object.keys(byKey).map(function (key) { return byKey[key]; })
                 .filter(function (group) { return group.length > 1; });
}

function numbered(names) {
    const result = names.slice();
    const taken = Object.create(null);
    for (const name of names) {
        taken[name.toLowerCase()] = true;
    }
    for (const group of clashes(names)) {
        for (let k = 1; k < group.length; k++) {
            const stem = names[group[k]].slice(0, -".blend".length);
            let n = k + 1;
            while (taken[(stem + "-" + n + ".blend").toLowerCase()]) {
                n += 1;
            }
            result[group[k]] = stem + "-" + n + ".blend";
            taken[result[group[k]].toLowerCase()] = true;
        }
    }
    return result;
}

// ---------------------------------------------------------------------------------------------------------------
// Tasks

function authorShotTask(plan, shot) {
    const argsBefore = BLENDER_OPTIONS.slice();
    const args = COMMAND.concat(["--script", plan.script]);
    if (plan.timeout > 0) {
        // The shot's own watchdog: it ends a Blender still running then, even one stuck in C code (exit code 1).
        args.push("--timeout", String(plan.timeout));
    }
    if (plan.inPlace) {
        args.push("--in-place");
    } else {
        args.push("--output", shot.output);
    }
    args.push("--report", shot.report);
    if (plan.dryRun) {
        args.push("--dry-run");
    }
    args.push(shot.path);

    const task = author.Task(shot.task, "blender");
    task.addCommand(author.Command("blender-render", {
        exe: plan.blender,
        exeArgs: "",
        argsBefore: argsBefore,
        blendfile: "", // The command opens the shot itself, with auto-run off; Blender must not open it first.
        args: args,
    }));
    return task;
}

// Our command has no step that gathers reports (only `apply` does, for shots it runs itself), so the last task
// only logs where each shot's output and report are. It runs once every shot task has completed.
function authorSummaryTask(plan) {
    const lines = [
        `Aesthetic Edits batch: ${plan.shots.length} shot${plan.shots.length === 1 ? "" : "s"} ` +
        (plan.dryRun ? "checked" : "edited") + " with " + plan.script +
        (plan.dryRun ? " (dry run: no .blend written)" : ""),
    ];
    for (const shot of plan.shots) {
        const written = plan.dryRun ? "" : (plan.inPlace ? " -> edited in place" : ` -> ${shot.output}`);
        lines.push(`${shot.path}${written}; report ${shot.report}`);
    }
    const task = author.Task("summary", "misc");
    task.addCommand(author.Command("echo", { message: lines.join("\n") }));
    return task;
}
